# What the controller is doing, one message per control step (or decimated).

# Control laws (fields law_x, law_y).
uint8 LAW_OFF = 0
uint8 LAW_SWING_UP = 1
uint8 LAW_FEEDBACK_LINEARIZATION = 2
uint8 LAW_HINF = 3
uint8 LAW_FAULT = 4

std_msgs/Header header
uint8 law_x                # law driving the X axis
uint8 law_y                # law driving the Y axis
string strategy            # compensation strategy, e.g. hybrid, hinf_dob_tustin

float64 friction_comp_x    # N, Tustin friction compensation added to the command
float64 friction_comp_y
float64 dob_x              # N, disturbance-observer compensation added
float64 dob_y
float64 disturbance_x      # N, DOB estimate of the equivalent disturbance
float64 disturbance_y
float64 compute_time_us    # time spent in this control step
