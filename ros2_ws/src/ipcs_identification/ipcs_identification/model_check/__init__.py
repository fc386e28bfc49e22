"""Model check: where the rig model disagrees with measured data, why, and the fitted fix.

`cli.main` is the command; `analysis.check` the whole check on one `data.Recording`;
`friction_map` the force/velocity map mode for friction rigs.
"""
