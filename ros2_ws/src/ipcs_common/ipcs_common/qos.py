"""QoS profiles: sensor data for the 500 Hz streams, reliable for the rest."""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

# State and commands as subscribed by the control loop: best effort, keep only the newest sample (a late
# one is useless).
SENSOR_DATA = qos_profile_sensor_data
# The 500 Hz streams as published (state, joint states, DAC, command): reliable with a 1 s history. A
# best-effort subscriber (the controller, the driver, a watcher over Wi-Fi) still gets best effort from
# it; a reliable one (the recorder) gets every sample re-sent after a stall of up to STREAM_DEPTH samples
# (best effort, a recorder starved on a loaded machine lost them: 343 of 4214 states of one composed run).
STREAM_DEPTH = 500
STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
CONTROL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
# Status, setpoints and diagnostics: reliable, a short history.
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
