# Task context x_c from the perception module (thesis sections 3.4.2, 4.3).
std_msgs/Header header
ObstacleSphere[] obstacles
geometry_msgs/Point table_border_left
geometry_msgs/Point table_border_right
geometry_msgs/Point table_surface
float64[] start_joints
float64[] goal_joints
geometry_msgs/Point start_position
geometry_msgs/Point goal_position
string object_type
string[] object_names
geometry_msgs/Pose[] object_poses
# joint state of articulated objects, e.g. "microwave/door_hinge"
string[] object_joint_names
float64[] object_joint_positions
