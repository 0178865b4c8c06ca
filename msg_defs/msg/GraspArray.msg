# A ranked list of grasps for one observed object, best first.
# header.frame_id: frame of every pose and contact in `grasps` (usually the frame of the input
# cloud, e.g. camera_optical_frame or world); header.stamp: stamp of the input cloud.
std_msgs/Header header

# Grasps in order of preference (descending score), after non-maximum suppression.
Grasp[] grasps

# Name of the planner that produced them (gpnet, gpnet_naive, antipodal, random).
string planner

# Wall-clock planning time for this cloud, seconds (segmentation excluded).
float64 planning_time

# Seed the planner sampled with (grasp_server's `seed` parameter when it planned): the same
# cloud, planner and seed give the same grasps (gpnet replay sets it again).
int64 seed
