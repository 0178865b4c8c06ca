"""The objects of the lift protocol when none are named (``gpnet protocol``, ``gpnet demo`` and
the grasp_trial node): six procedural categories and two pybullet_data models, each a spec that
:func:`gpnet_ros.objects.loaders.parse_object_spec` reads."""

DEFAULT_OBJECTS = ["soda_can:1001", "mug:1002", "bottle:1003", "cuboid:1008", "bowl:1005", "tissue_box:1004",
                   "pybullet_data/objects/mug.urdf", "pybullet_data/duck_vhacd.urdf"]
