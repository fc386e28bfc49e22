"""ROS glue shared by the ipcs nodes. The math lives in the ROS-free packages."""
