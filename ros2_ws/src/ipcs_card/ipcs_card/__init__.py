"""The rig's 4-axis motion card on CAN: frame protocol (ROS-free), node parameters and the bus."""
