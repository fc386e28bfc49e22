"""Identification of the rig's friction as in the paper's Section 3 (eqs. (3)-(8), Figures 4-6).

* `sequence`: the excitation (velocity-loop speed steps, breakaway ramps, joint free oscillation),
  one sample at a time, ROS-free; the same code runs in process and behind the driver.
* `fit`: finds the phases in any recording (CSV contract or bag) and fits eqs. (5), (6), the
  breakaway level and eq. (8).
* `output`: the identified rig parameter file and the report.
"""
