# Every object segmentation_node found in one scene cloud, largest first.
# header: the scene cloud's frame and stamp.
std_msgs/Header header

SegmentedObject[] objects

# id of the target object (the one published on /object_points); -1 when none was found.
int32 target_id

# How the target was chosen: largest, nearest (to target_point), nearest_camera (to the frame
# origin) or highest (above the table).
string target_rule
