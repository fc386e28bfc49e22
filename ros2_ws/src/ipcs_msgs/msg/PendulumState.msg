# The rig's measured state at one 500 Hz sample, published by the driver.
# SI units. Signs follow the paper's eq. (13): x, y positive along the table's
# +x, +y; theta positive when the pendulum head is displaced toward +x, phi
# positive when it is displaced toward +y.

# Driver states (field driver_state).
uint8 DRIVER_UNCONFIGURED = 0
uint8 DRIVER_DISARMED = 1
uint8 DRIVER_ARMED = 2
uint8 DRIVER_FAULT = 3
uint8 DRIVER_ESTOP = 4

std_msgs/Header header     # stamp: time of the sample (sim time in lockstep)
uint32 sample_counter      # the card's sample counter (wraps)

float64 x                  # m, cart position on the X axis
float64 y                  # m, cart position on the Y axis
float64 theta              # rad, pendulum angle toward +x
float64 phi                # rad, pendulum angle toward +y
float64 x_dot              # m/s, alpha-beta estimate
float64 y_dot              # m/s
float64 theta_dot          # rad/s
float64 phi_dot            # rad/s

int32 x_counts             # raw encoder counts: 1.25 um per count
int32 y_counts
int32 theta_counts         # raw encoder counts: 0.05 deg per count
int32 phi_counts

uint8 driver_state
