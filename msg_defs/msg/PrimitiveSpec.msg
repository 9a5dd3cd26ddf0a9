# One action primitive p_i of a sequential task with its subgoal parameter g_i (thesis section 4.3).
string name
string subgoal_name
float64 subgoal_initial_mean
float64 subgoal_std
