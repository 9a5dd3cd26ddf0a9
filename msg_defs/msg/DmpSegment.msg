# One DMP of a learned skill (thesis eqs 2.1-2.5): weights are row-major (dimension, basis function).
string label
int32 start_index
int32 end_index
float64 duration
float64[] start
float64[] goal
uint32 n_basis
float64[] weights
float64 error
