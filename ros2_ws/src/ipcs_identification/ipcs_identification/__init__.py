"""Offline identification of the rig from measured data (ROS-free).

`model_check` finds where the rig model disagrees with a recording, names the cause and writes the
extended parameter file.
"""
