# The supporting table plane found by segmentation, latched for consumers (grasp_server uses it
# to build the object frame: origin on the table under the object's centre, z up).
# header.frame_id: frame in which the plane is expressed; header.stamp: the source cloud's stamp.
std_msgs/Header header

# Plane a*x + b*y + c*z + d = 0 in header.frame_id, unit normal (a, b, c) pointing up,
# away from the table (towards the object side). d in metres.
float64[4] coefficients

# Centroid of the object cluster projected onto the plane, metres, header.frame_id.
geometry_msgs/Point object_base

# True when a plane was found; false means coefficients are meaningless.
bool valid
