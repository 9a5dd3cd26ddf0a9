# A joint trajectory with its per-point, per-joint variance (ProMP Sigma_D, thesis eq. 3.5).
# variance is row-major (point, joint); empty when unknown.
std_msgs/Header header
string skill_name
trajectory_msgs/JointTrajectory trajectory
float64[] variance
