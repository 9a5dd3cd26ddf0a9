# A learned subgoal policy mu_g(s) = W phi(s), N(mu_g(s), Sigma_g) (thesis eq. 4.12).
# weights is row-major (subgoal, feature). kernel_bandwidth 0: phi(s) are the pose features named in
# feature_names; > 0: phi(s) are normalised Gaussian kernels of the pose features around kernel_centres
# (row-major (feature, 5): handle x, y, z, cos yaw, sin yaw), widths kernel_bandwidth x the training grid
# spacing (0.05 m, 0.05 m, 0.05 m, 0.25, 0.25).
std_msgs/Header header
string task
string[] subgoal_names
string[] feature_names
float64[] weights
float64[] subgoal_std
float64[] kernel_centres
float64 kernel_bandwidth
float64 train_error
float64 test_error
uint32 n_training_states
