# Driver parameters (ros2 run ipcs_driver driver --ros-args --params-file driver.yaml).
# SI units. Every key is checked: an unknown key, a wrong type or a non-physical value stops the
# node with one line and exit code 2. See docs/driver.md.
/**:
  ros__parameters:
    rig_params_file: ""                 # rig parameter YAML; "" = the paper's values
    # The bus. Simulator: python-can-remote's hub. Real rig, e.g.:
    #   socketcan: can_interface: socketcan, can_channel: can0 (bit rate set with `ip link`)
    #   PEAK:      can_interface: pcan, can_channel: PCAN_USBBUS1, can_bitrate: 1000000
    can_interface: remote
    can_channel: ws://127.0.0.1:54701/
    can_bitrate: 0                      # 0: leave the interface's setting
    card_protocol:                      # docs/card_protocol.md; -1 IDs follow node_id (CANopen)
      node_id: 1
      sync_id: -1                       # -1: the card samples on its own clock; >= 0: we send SYNC
      byte_order: little
      count_bytes: 3
      heartbeat_period_s: 0.1
    autostart: true                     # configure + activate at start (else drive the lifecycle)
    auto_arm: false                     # true: arm once, when the card is enabled and a controller commands
    estimator_alpha: 0.0                # 0: critically damped alpha-beta at 228.6 rad/s
    safety:
      watchdog_s: 0.05                  # no fresh command for this long -> DAC 0 + FAULT
      sample_timeout_s: 0.02
      heartbeat_timeout_s: 0.35         # 3.5 card heartbeat periods; 0: none
      position_limit_m: [0.15, 0.15]    # soft limits |x|, |y|
      max_output_v: 0.0                 # 0: the DAC's full +-10 V
      over_stop_tolerance_rad: 0.008726646259971648   # 0.5 deg past the 18 deg stop -> FAULT
      fall_margin_rad: 0.017453292519943295           # 1 deg
      left_stop_margin_rad: 0.03490658503988659       # 2 deg
    lockstep_controller_timeout_s: 0.2  # lockstep: wall time to wait for the controller's answer
    lockstep_controller_wait_s: 5.0     # lockstep: wait this long for a controller before sample 0
    realtime_priority: 30               # real time: SCHED_FIFO of the CAN reader thread; 0: normal
    diagnostics_period_s: 1.0
    publish_joint_states: true
