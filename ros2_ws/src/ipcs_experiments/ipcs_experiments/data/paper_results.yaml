# The paper's published results and the settings of its experiments: the one place they are written.
# Every number here is read off the paper (/work/shared/paper/hybrid-controller-biaxial-ipcs.txt, Section 5,
# Table VI, Figures 13-14); the experiments, the report and the tests read them through
# ipcs_experiments.paper_results.load_paper_results. Choices of this project (the battery's speed, where the
# swing-up starts, run lengths) are not here: they are in definitions.py with their reasons. Properties of the
# rig itself (Table III, the 18 deg stops, the 320 mm travel) are rig parameters: ipcs_model/config/paper.yaml.

table_vi:
  # Table VI, steady-state errors of the seven compensation strategies (largest over the run).
  # The keys are ipcs_control.strategies.TABLE_VI's names, in the table's order.
  hinf_dob_tustin: {label: "H-inf + DOB + Tustin (this study)", theta_deg: 0.1, phi_deg: 0.1, x_mm: 1.4, y_mm: 1.2}
  hinf: {label: "H-inf", theta_deg: 0.45, phi_deg: 0.85, x_mm: 5.7, y_mm: 10.0}
  hinf_dob: {label: "H-inf + DOB", theta_deg: 0.3, phi_deg: 0.75, x_mm: 5.1, y_mm: 8.5}
  hinf_tustin: {label: "H-inf + Tustin", theta_deg: 0.1, phi_deg: 0.1, x_mm: 1.6, y_mm: 1.3}
  hinf_tustin_no_coulomb: {label: "H-inf + (Tustin - Coulomb)", theta_deg: 0.3, phi_deg: 0.75, x_mm: 4.5, y_mm: 9.0}
  hinf_tustin_no_viscous: {label: "H-inf + (Tustin - viscous)", theta_deg: 0.1, phi_deg: 0.1, x_mm: 2.1, y_mm: 1.6}
  hinf_tustin_no_stribeck: {label: "H-inf + (Tustin - Stribeck)", theta_deg: 0.1, phi_deg: 0.1, x_mm: 1.8, y_mm: 1.5}

# "improves the control performance more than 7 times as compared with the method of no friction compensation"
compensation_improvement_min: 7.0

moa_deg:
  # Section 5, experiment 1: maximum operation angle |Theta|max = [X, Y]
  hybrid: {x: 14.0, y: 12.0}
  hinf_only: {x: 8.0, y: 7.0}

battery_impact_times_s: [1.0, 9.9]   # Figure 13: the 9 V battery hits the head at 1 s and 9.9 s

shift:                          # Figure 14: "a 75 mm rapid shift backward and forward"
  distance_mm: 75.0
  undershoot_times_s: [0.4, 10.4]    # where the non-minimum phase shows

inclined:                       # Section 5, experiment 3: the H-inf-form slot
  inclination_deg: 10.0
  step_mm: 0.1
  slot_width_mm: 22.0

head:                           # Section 5, experiment 4, and the typical head of the others
  light: {mass_g: 50.0, height_cm: 8.0}
  typical: {mass_g: 250.0, height_cm: 32.0}
