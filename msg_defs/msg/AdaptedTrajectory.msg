# An MPC-adapted trajectory with what it was adapted from (thesis section 3.4.2): the coactive
# feedback service compares operator feedback against it.
std_msgs/Header header
TrajectoryWithVariance imitation
trajectory_msgs/JointTrajectory adapted
TaskContext context
RewardWeights weights
float64[] min_clearance
float64 mean_step_time
float64 max_step_time
bool constraints_satisfied
