"""The rclpy nodes (one module each, ``main`` is the console script) and the operator tool ``feedback_tool``.
They declare parameters, wire topics, services and actions, and convert messages; the work is done below."""
