# Parallel gripper state (Baxter electric gripper): position in percent of the full opening.
std_msgs/Header header
float64 position
bool gripping
bool moving
string gripped_object
