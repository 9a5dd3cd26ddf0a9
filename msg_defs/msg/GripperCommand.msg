# Parallel gripper command: position in percent of the full opening (0 closed .. 100 open).
float64 position
float64 force
