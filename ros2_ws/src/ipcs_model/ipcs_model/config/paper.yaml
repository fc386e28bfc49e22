# The rig of the paper: Table III, eq. (7) and eq. (8). SI units throughout.
# Load it with ipcs_model.params.load_rig_params(); every key here is required,
# except the optional `imperfections` section (see docs/model.md).
gravity_m_s2: 9.81

cart:
  x:
    mass_kg: 3.1                      # m0x, the X stage alone
    servo_gain_n_per_v: 2.3           # Ka*Kt*Kn of the X driver
    friction:                         # Tustin, eq. (7a)
      positive: {coulomb_n: 0.4151, stiction_n: 0.54, stribeck_velocity_m_s: 7.389e-4, viscous_n_s_per_m: 11.1871}
      negative: {coulomb_n: 0.4701, stiction_n: 0.55, stribeck_velocity_m_s: 8.392e-4, viscous_n_s_per_m: 12.976}
  y:
    mass_kg: 14.2                     # m0y, the Y stage, carrying the X stage
    servo_gain_n_per_v: 10.57
    friction:                         # Tustin, eq. (7b)
      positive: {coulomb_n: 1.7789, stiction_n: 2.4311, stribeck_velocity_m_s: 3.662e-3, viscous_n_s_per_m: 54.7558}
      negative: {coulomb_n: 2.116, stiction_n: 2.9596, stribeck_velocity_m_s: 4.094e-3, viscous_n_s_per_m: 68.5919}

pendulum:
  head_mass_kg: 0.25                  # m1
  rod_mass_kg: 0.05                   # m2
  head_length_m: 0.32                 # l1, joint to head
  rod_half_length_m: 0.1675           # l2
  head_inertia_kg_m2: 8.6e-3          # J1 as printed in Table III
  rod_inertia_kg_m2: 4.68e-4          # J2 = m2 (2 l2)^2 / 12
  joint_radius_m: 0.0045              # r_joint
  joint_coulomb_n: {theta: 0.168, phi: 0.168}      # jc, eq. (8)
  joint_viscous_kg_per_s: {theta: 45.0, phi: 30.0} # jd, eq. (8)
  stop_angle_deg: 18.0                # mechanical stop of the universal joint

hardware:
  sample_rate_hz: 500.0
  dac_bits: 16
  dac_range_v: 10.0                   # +-10 V
  cart_counts_per_rev: 4000           # 1000 P/R x4
  ball_screw_pitch_m: 0.005           # 1.25 um per count
  angle_counts_per_rev: 7200          # 1800 P/R x4, 0.05 deg per count
  table_travel_m: 0.32                # 320 x 320 mm operating range
