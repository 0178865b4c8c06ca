# One 6-DOF parallel-jaw grasp (Robotiq 2F-85 style), expressed in the frame of the
# enclosing message's header (e.g. GraspArray.header.frame_id).
#
# Grasp (TCP) frame, the same everywhere in gpnet_ros:
#   origin = midpoint between the two finger pads (the grasp centre),
#   +z     = approach direction (from the palm towards the object),
#   +x     = closing axis (from contact_1 towards contact_2),
#   +y     = z cross x.
# A grasp and the same grasp turned 180 deg about its z axis are the same grasp.

# Pose of the grasp frame; orientation is a unit quaternion (x, y, z, w).
geometry_msgs/Pose pose

# Pose of the arm's tool0 (flange) frame that puts the grasp frame here: pose * Tz(-tcp_offset)
# (grasp_server's tcp_offset parameter, the 2F-85 on a UR flange: 0.14 m). What MoveIt or an IK
# solver for the arm's tool0 needs.
geometry_msgs/Pose tool0_pose

# tool0 pose of the pre-grasp: the grasp backed off along -approach by grasp_server's
# approach_distance parameter (metres), same orientation.
geometry_msgs/Pose pre_grasp_pose

# Opening width at the contacts, metres: |contact_2 - contact_1|, in [0, 0.085].
float64 width

# Confidence in [0, 1] from the planner (GPNet: the grasp classification head); higher is better.
float64 score

# The two contact points on the object surface, metres, in the header's frame.
geometry_msgs/Point contact_1
geometry_msgs/Point contact_2

# Pitch angle phi, radians in (-pi, pi]: rotation of the approach direction about the closing
# axis, phi = 0 being the most top-down approach (approach = -z of the table frame projected
# onto the plane normal to the closing axis).
float64 pitch

# Planner-specific extra score (GPNet: antipodal validity in [0, 1]); NaN when not provided.
float64 antipodal_score

# id of the object this grasp is for: SegmentedObject.id in the /objects message of the same
# stamp (segmentation_node); -1 when not known (a cloud given without a scene).
int32 object_id
