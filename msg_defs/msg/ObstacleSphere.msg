# An obstacle abstracted as a sphere {O_k, d_k} (thesis section 3.4.2.1).
string name
geometry_msgs/Point center
float64 radius
