# A force command for the two cart axes and its conversion to the motor drivers.
# The controller fills the forces (and its own conversion); the driver applies
# its limits and publishes what it actually wrote to the card on /ipcs/dac.
# Signs: force positive pushes the cart toward +x / +y.

std_msgs/Header header     # stamp: the state sample this command answers
uint32 sequence            # increments with every command
uint32 state_sample_counter  # sample_counter of the PendulumState it answers

float64 force_x            # N
float64 force_y            # N
float64 volts_x            # V at the driver input: force / servo gain (2.3 N/V X, 10.57 N/V Y)
float64 volts_y            # V
int16 dac_code_x           # 16-bit DAC code over +-10 V (32767 = +10 V), saturated
int16 dac_code_y
