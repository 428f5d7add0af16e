"""The few ROS helpers every node needs."""
