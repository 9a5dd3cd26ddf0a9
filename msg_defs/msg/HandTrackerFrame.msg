# One frame of a markerless hand tracker (FORTH Kinect tracker), camera frame, metres.
std_msgs/Header header
uint32 demonstration_index
geometry_msgs/Point palm
geometry_msgs/Point thumb_tip
geometry_msgs/Point index_tip
float32 confidence
