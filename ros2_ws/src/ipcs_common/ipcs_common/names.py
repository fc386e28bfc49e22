"""Topic and service names of the suite, in one place."""

STATE = "/ipcs/state"                      # ipcs_msgs/PendulumState, 500 Hz, sensor-data QoS
JOINT_STATES = "/joint_states"             # sensor_msgs/JointState, same samples
COMMAND = "/ipcs/command"                  # ipcs_msgs/ActuatorCommand, controller -> driver
DAC = "/ipcs/dac"                          # ipcs_msgs/ActuatorCommand, what the driver wrote to the card
CONTROLLER_STATUS = "/ipcs/controller/status"  # ipcs_msgs/ControllerStatus
SETPOINT = "/ipcs/setpoint"                # ipcs_msgs/Setpoint
DIAGNOSTICS = "/diagnostics"               # diagnostic_msgs/DiagnosticArray
CLOCK = "/clock"                           # rosgraph_msgs/Clock, lockstep simulation only
RIG_TRUTH = "/ipcs/rig/true_state"         # ipcs_msgs/PendulumState, simulated rig only
RIG_DAC = "/ipcs/rig/dac"                  # ipcs_msgs/ActuatorCommand: the card's DAC output at every change

ARM = "/ipcs/driver/arm"                   # std_srvs/Trigger
DISARM = "/ipcs/driver/disarm"             # std_srvs/Trigger
ESTOP = "/ipcs/driver/estop"               # std_srvs/Trigger
SET_STRATEGY = "/ipcs/controller/set_strategy"  # ipcs_msgs/SetStrategy
CONTROLLER_ARM = "/ipcs/controller/arm"    # std_srvs/Trigger: (re)start swing-up / balance
APPLY_DISTURBANCE = "/ipcs/rig/apply_disturbance"  # ipcs_msgs/ApplyDisturbance

JOINT_NAMES = ("cart_x", "cart_y", "pendulum_theta", "pendulum_phi")
