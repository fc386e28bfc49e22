# Simulated rig parameters (ros2 run ipcs_sim rig --ros-args --params-file rig.yaml).
# SI units. Every key is checked: an unknown key, a wrong type or a non-physical value stops the
# node with one line and exit code 2. See docs/driver.md.
/**:
  ros__parameters:
    rig_params_file: ""                 # rig parameter YAML (a variant, a perturbed rig); "" = the paper's
    can_interface: remote
    can_channel: ws://127.0.0.1:54701/
    can_bitrate: 0
    card_protocol:                      # must match the driver's
      node_id: 1
      sync_id: -1                       # -1: the card samples on its own clock; >= 0: one sample per SYNC
      byte_order: little
      count_bytes: 3
      heartbeat_period_s: 0.1
    mode: realtime                      # realtime (500 Hz wall clock) or lockstep (/clock, reproducible)
    seed: 0
    # [x, y, theta, phi, x_dot, y_dot, theta_dot, phi_dot]: at rest on the +18 deg theta stop.
    initial_state: [0.0, 0.0, 0.3141592653589793, 0.0, 0.0, 0.0, 0.0, 0.0]
    hold_until_enabled: true            # the plant waits at initial_state for the card's first ENABLE
    inclination_rad: [0.0, 0.0]         # table tilt; the paper's slot test: [0.17453292519943295, 0.0]
    encoder_noise_counts: 0.0
    stop_restitution: 0.0
    lockstep_timeout_s: 1.0             # lockstep: wall time to wait for the driver's answer
    card_watchdog_s: 0.05               # the card's own watchdog (second line behind the driver's)
    limit_switch_m: 0.155               # cart limit switches (the table's half travel is 0.16 m)
    realtime_priority: 20               # real time: SCHED_FIFO of the tick thread; 0: normal
    publish_truth: true
    diagnostics_period_s: 1.0
