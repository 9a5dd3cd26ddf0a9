# A learned hand skill (thesis section 2.3.4): n+3 DMPs, key points, relative motion vectors, finger gap.
std_msgs/Header header
string name
uint32 version
string task
float64 motion_weight
float64 dt
DmpSegment[] segments
float64[] key_times
geometry_msgs/Point[] key_points
geometry_msgs/Vector3[] motion_vectors
float64 finger_gap
float64 error_reach
float64 error_manipulation
float64 error_withdraw
float64 error_total
