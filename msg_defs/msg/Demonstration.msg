# One whole demonstration after ingest (thesis section 2.3.1): robot base frame, relative to the
# demonstrator's body centre, smoothed. Hand demonstrations fill the Cartesian arrays; joint-space
# (kinesthetic) demonstrations fill joint_trajectory instead.
std_msgs/Header header
string name
string task
string source
float64[] times
geometry_msgs/Point[] palm
geometry_msgs/Point[] thumb_tip
geometry_msgs/Point[] index_tip
float64[] finger_gap
trajectory_msgs/JointTrajectory joint_trajectory
