# Variant of the paper's experiment 4: a 50 g head 8 cm above the joint.
# Only m1, l1 and J1 change; J1 is rescaled as m1 l1^2 scaled the printed value
# (8.6e-3 * (0.05*0.08^2)/(0.25*0.32^2)). See docs/model.md for why Table V's
# row for this head does not follow from these values.
gravity_m_s2: 9.81
cart:
  x:
    mass_kg: 3.1
    servo_gain_n_per_v: 2.3
    friction:
      positive: {coulomb_n: 0.4151, stiction_n: 0.54, stribeck_velocity_m_s: 7.389e-4, viscous_n_s_per_m: 11.1871}
      negative: {coulomb_n: 0.4701, stiction_n: 0.55, stribeck_velocity_m_s: 8.392e-4, viscous_n_s_per_m: 12.976}
  y:
    mass_kg: 14.2
    servo_gain_n_per_v: 10.57
    friction:
      positive: {coulomb_n: 1.7789, stiction_n: 2.4311, stribeck_velocity_m_s: 3.662e-3, viscous_n_s_per_m: 54.7558}
      negative: {coulomb_n: 2.116, stiction_n: 2.9596, stribeck_velocity_m_s: 4.094e-3, viscous_n_s_per_m: 68.5919}
pendulum:
  head_mass_kg: 0.05
  rod_mass_kg: 0.05
  head_length_m: 0.08
  rod_half_length_m: 0.1675
  head_inertia_kg_m2: 1.075e-4
  rod_inertia_kg_m2: 4.68e-4
  joint_radius_m: 0.0045
  joint_coulomb_n: {theta: 0.168, phi: 0.168}
  joint_viscous_kg_per_s: {theta: 45.0, phi: 30.0}
  stop_angle_deg: 18.0
hardware:
  sample_rate_hz: 500.0
  dac_bits: 16
  dac_range_v: 10.0
  cart_counts_per_rev: 4000
  ball_screw_pitch_m: 0.005
  angle_counts_per_rev: 7200
  table_travel_m: 0.32
