"""The paper's mathematics, free of ROS and of the simulator."""
