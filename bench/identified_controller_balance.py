"""Issue 13's closing of the loop, as figures: the default controller on perturbed rigs (not part of `make test`).

    python bench/identified_controller_balance.py [--seeds 1 2 3] [--amplitudes-cm 0 1 2 3] [--seconds 20]

For each seed: the perturbed friction file (rig_friction.simulated.perturbed_friction), the in-process
identification on it, then the default HybridController designed from three files (the identified one, the true
one, the paper's) balancing the true rig from the model check's start angles, with the cart setpoint fixed
(amplitude 0) or following the model check's multisine of the given peak. Prints one line per run: the largest
|theta|, |phi| over the run and the largest |x|, |y| over its last half. `make test` holds the fixed-setpoint
case of seed 1 (test_rig_friction_recovery.py).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from ipcs_control.hybrid_controller import HybridController
from ipcs_identification.model_check.simulated_recordings import balancing_scenario
from ipcs_identification.rig_friction.fit import identify
from ipcs_identification.rig_friction.output import write_params
from ipcs_identification.rig_friction.simulated import perturbed_friction, simulate_identification
from ipcs_model.params import default_params_path, load_rig_params
from ipcs_sim.scenario import Scenario
from ipcs_sim.simulate import simulate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--amplitudes-cm", type=float, nargs="+", default=[0.0, 1.0, 2.0, 3.0])
    parser.add_argument("--seconds", type=float, default=20.0)
    args = parser.parse_args()
    paper = load_rig_params()
    with tempfile.TemporaryDirectory() as scratch:
        for seed in args.seeds:
            true = perturbed_friction(paper, seed)
            cart, joint = simulate_identification(true, paper, seed=seed)
            identified = write_params(identify([cart, joint], paper), default_params_path(),
                                      Path(scratch) / f"identified_{seed}.yaml")
            for amplitude_cm in args.amplitudes_cm:
                multisine = balancing_scenario(true, args.seconds, seed, amplitude_m=amplitude_cm / 100)
                scenario = multisine if amplitude_cm else Scenario(params=true, initial_state=multisine.initial_state,
                                                                   name="balancing-at-rest")
                for label, design_file in (("identified", identified), ("true", true), ("paper", paper)):
                    run = simulate(HybridController(design_file), scenario, args.seconds, seed)
                    angles_deg = np.degrees(np.abs(run.true_state[:, 2:4])).max(axis=0)
                    second_half = run.true_state[run.t >= run.t[-1] / 2]
                    carts_mm = 1e3 * np.abs(second_half[:, 0:2]).max(axis=0)
                    print(f"seed {seed}  setpoint multisine {amplitude_cm:g} cm  controller from the {label:10s} "
                          f"file: largest theta/phi {angles_deg[0]:.2f}/{angles_deg[1]:.2f} deg, "
                          f"last half |x|/|y| {carts_mm[0]:.1f}/{carts_mm[1]:.1f} mm", flush=True)


if __name__ == "__main__":
    main()
