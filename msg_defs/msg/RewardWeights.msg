# Reward weights w = [w_D, w_C, w_E] of thesis eq. 3.21, learned per manipulated-object type.
std_msgs/Header header
string object_type
uint32 iteration
float64[] imitation
float64 control
float64[] response
