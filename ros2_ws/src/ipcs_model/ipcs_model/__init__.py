"""The one model of the rig (ROS-free): parameters, dynamics, friction, actuator, sensors, estimation."""
