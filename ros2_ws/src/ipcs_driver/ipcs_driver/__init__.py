"""The motion-card driver: CAN protocol codec and safety supervisor (ROS-free cores)."""
