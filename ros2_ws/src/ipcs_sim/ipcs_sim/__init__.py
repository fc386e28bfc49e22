"""The simulated rig without ROS: plant (RigPlant), scenario (Scenario and its events), simulate (closed loop)."""
