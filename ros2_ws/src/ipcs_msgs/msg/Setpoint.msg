# Cart position setpoint for the H-infinity region (m, table frame).
std_msgs/Header header
float64 x_d
float64 y_d
# false: take it with the next state. true: take it from the state whose sample_counter is
# apply_at_sample_counter on (a schedule sent ahead lands on its sample, however late it arrives
# before then; one that arrives after is taken at once and counted as late).
bool scheduled
uint32 apply_at_sample_counter
