"""QoS profiles: the 500 Hz streams (published reliable, subscribed best effort by the loop), reliable for the rest."""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

# State and commands as the control loop subscribes to them: best effort, keep only the newest sample
# (a late one is useless).
SENSOR_DATA = qos_profile_sensor_data
CONTROL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
# The 500 Hz streams as published (state, joint states, DAC, command, controller status): reliable with a
# 1 s history. A best-effort subscriber (the controller, the driver, a watcher over Wi-Fi) still gets best
# effort from it; a reliable one (the recorder) gets every sample re-sent after a stall of up to
# STREAM_DEPTH samples (best effort, a recorder starved on a loaded machine lost 343 of 4214 states of a
# composed lockstep run, 2026-12-17, load 8.6).
STREAM_DEPTH = 500
STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# Status, setpoints and diagnostics: reliable, a short history.
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
