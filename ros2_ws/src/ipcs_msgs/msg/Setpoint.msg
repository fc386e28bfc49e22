# Cart position setpoint for the H-infinity region (m, table frame).
std_msgs/Header header
float64 x_d
float64 y_d
