# Controller parameters (ros2 run ipcs_control controller --ros-args --params-file controller.yaml).
# SI units. Every key is checked: an unknown key, a wrong type or a non-physical value stops the
# node with one line and exit code 2. See docs/controller_node.md.
/**:
  ros__parameters:
    rig_params_file: ""                 # rig parameter YAML; "" = the paper's values
    strategy: hybrid                    # hybrid, hinf_only, or a Table VI row (hinf, hinf_dob, ...)
    auto_arm: true                      # arm at the first state it may run on (else: service /ipcs/controller/arm)
    require_driver_armed: true          # laws run only on states the driver reports as ARMED
    status_decimation: 1                # /ipcs/controller/status every N steps (and on every law change)
    diagnostics_period_s: 1.0
    realtime_priority: 25               # SCHED_FIFO for the executor and DDS threads (0: normal scheduling)
    # The controller configuration: any key of ipcs_control/design.py DEFAULT_CONFIG, as ROS
    # parameters (nested here, dotted on the command line: -p hinf.gamma_factor:=1.1). Keys not
    # given keep the library's defaults (the paper's). Floats need a decimal point (30.0, not 30).
    # Examples, with the defaults:
    # friction_compensation: {zero_band_counts_per_sample: 1.0}
    # timing: {command_delay_samples: 1}                            # the card applies a command a tick late
    # dob: {cutoff_hz: 100.0, velocity: position_difference}       # or rate_estimate
    # feedback_linearization:
    #   k_angle: {x: 254.5, y: 145.6}
    #   k_rate: {x: 32.02, y: 24.3}
    # nominal_cart: {damping: none}                                 # or table_iv, table_iv_dob_only (the paper's)
    # hinf: {w1_gain: 2.4, w1_zero_rad_s: 5.0, w1_pole_rad_s: 12.0, w2_position: 400.0, w2_angle: 360.0,
    #        w1_scaling: servo_gain, gamma_factor: 1.0, reduced_order: 4, anti_windup: observer,
    #        setpoint_rate_m_s: 0.1, angle_trim_s: 5.0, angle_trim_limit_deg: 0.5}
    # (angle_trim_s: 5.0 holds the cart at its setpoint on a tilted table or with an angle encoder zero
    # offset: docs/control.md section 4b.)
    # dither: {frequency_hz: 50.0, amplitude_n: {x: 0.0, y: 0.0}, max_angle_deg: 1.5}
    # The paper's design as printed: nominal_cart.damping table_iv_dob_only, hinf.w2_position 30.0,
    # hinf.w2_angle 90.0, hinf.anti_windup none, hinf.angle_trim_s 0.0, dither.amplitude_n 0.0 on both axes
    # (ipcs_control.design.PAPER_DESIGN).
    # switching: {hinf_enter_deg: 3.0, hinf_exit_deg: 3.5, fl_max_deg: 12.0, fault_deg: 12.5,
    #             hinf_start: cost_to_go, start_cost: {position: 1.0e6, angle: 8100.0, force: 1.0}}
    # swing_up: {voltage_v: 6.0, reference_angle_deg: 18.0, push_duration_s: 0.5, timeout_s: 3.0,
    #            first_push: away_from_head, travel_margin_m: 0.01}
    # catch: {law: feedback_linearization, horizon_s: 1.5, block_samples: 5, travel_limit_m: 0.15,
    #         force_fraction: 0.95, handover_rate_deg_s: 5.0, handover_speed_m_s: 0.05}
    # (law: mpc is the constraint-aware catch: a linear programme per 10 ms block, solved a block ahead, on a
    #  worker thread against the wall clock; it needs the Python package highspy: docs/control.md, section 5b)
