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
# The 500 Hz streams as published (state, joint states, DAC, command, controller status, the rig's truth):
# reliable with a 4 s history at 500 Hz. A best-effort subscriber (the controller, the driver, a watcher
# over Wi-Fi) still gets best effort from it; a reliable one (the recorder) gets every sample re-sent
# after it stalled, as long as the writer still holds it when the reader asks (Fast DDS's heartbeat,
# every 3 s by default). bench/recorder_keeps_up.py, 3 topics at 500 Hz, the recorder stopped (SIGSTOP):
# best effort lost 3.8 % (0.5 s stopped), depth 500 3.8 % (1.5 s), depth 2000 none (1.5 s); 2026-12-17,
# load 18-20 (docs/performance.md, "The recorder keeps up"). 10000: a composed lockstep run publishes
# faster than real time, and the demo at load 5-8 (30 s, ~1x) lost 97 states in a burst at depth 2000
# (2026-12-17): the history must outlast the 3 s heartbeat at that rate, and a stall of the recorder.
STREAM_DEPTH = 10000
STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# Status, setpoints and diagnostics: reliable, a short history.
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
