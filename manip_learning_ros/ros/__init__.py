"""The ROS layer: message conversions, node helpers, the graph description and its runner, the MCAP recorder
and the ROS-backed robot that the chapter 4 planner drives. Only this subpackage and ``nodes`` import rclpy."""
