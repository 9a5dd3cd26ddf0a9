# A learned subgoal policy mu_g(s) = W phi(s), N(mu_g(s), Sigma_g) (thesis eq. 4.12).
# weights is row-major (subgoal, feature).
std_msgs/Header header
string task
string[] subgoal_names
string[] feature_names
float64[] weights
float64[] subgoal_std
float64 train_error
float64 test_error
uint32 n_training_states
