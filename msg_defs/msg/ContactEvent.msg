# A contact between a robot link and a scene object.
builtin_interfaces/Time stamp
string robot_link
string object_name
string object_link
geometry_msgs/Point position
float64 normal_force
