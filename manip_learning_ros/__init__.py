"""Baxter skill learning from demonstrations and practice (Mao, 2017) as a ROS 2 node graph."""
