# An obstacle abstracted as a sphere {O_k, d_k} (thesis section 3.4.2.1).
# An object may be several spheres (its sphere cover): the spheres of a TaskContext with the same name are
# one object, with one set of reward weights (mpc_adapter, coactive_feedback); an unnamed sphere is an
# object of its own.
string name
geometry_msgs/Point center
float64 radius
