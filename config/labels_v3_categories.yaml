# labels/gpnet_v3_categories: the paper's 8 categories as labels/gpnet_v2 has them (seed 1, 50 per
# category, the same generator settings and splits), built with shape version 3: cylinders no
# flatter than they are wide (gpnet_ros.objects.procedural.SHAPE_VERSIONS). Every other object is
# the same as in labels/gpnet_v2's categories shard.
#   gpnet data labels config/labels_v3_categories.yaml --work data/gpnet_v3_labels --out labels/gpnet_v3_categories
generator:
  grasps_per_object: 200
  views: 0
  test_fraction: 0.15
  val_fraction: 0.05
  seed: 0
shards:
  - {name: categories, seed: 1, per_category: 50, shape_version: 3}
