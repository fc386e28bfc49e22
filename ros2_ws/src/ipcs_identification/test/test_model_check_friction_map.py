"""Friction-velocity maps: Coulomb + viscous against Tustin's eq. (2), cross-validated."""

from pathlib import Path

import numpy as np
import pytest

from ipcs_identification.model_check import friction_map as fm
from ipcs_identification.model_check.data import ModelCheckInputError

# The rack-and-pinion data set travels with the package (data/rack_pinion_friction).
REAL = Path(__file__).resolve().parents[1] / "data" / "rack_pinion_friction"


def synthetic(tmp_path, level, vs=0.01, tc=5.0, td=20.0, noise=0.3, seed=0, mass=0.0):
    """A run up to 0.4 m/s and back, friction from eq. (2) plus noise, written as t,v,force."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 2.0, 0.001)
    v = 0.4 * np.sin(np.pi * t / 2.0) ** 2
    f = tc + level * np.exp(-v / vs) + td * v + rng.normal(0.0, noise, t.size)
    force = f + mass * np.gradient(v, t)
    path = tmp_path / "f.csv"
    np.savetxt(path, np.column_stack([t, v, force]), delimiter=",", header="t,v,force", comments="")
    return fm.load_friction_data([path], mass_kg=mass)


def test_stribeck_term_is_recovered_and_gains_held_out(tmp_path):
    result = fm.analyse_friction_map(synthetic(tmp_path, level=3.0, mass=12.0))
    d = result.main
    assert d.stribeck.stribeck_level_n == pytest.approx(3.0, rel=0.15)
    assert d.stribeck.stribeck_velocity_m_s == pytest.approx(0.01, rel=0.2)
    assert d.stribeck.coulomb_n == pytest.approx(5.0, rel=0.05)
    # Held out, the Tustin map leaves only the noise (0.3 N); Coulomb + viscous leaves the hump too.
    assert d.cv_rms_stribeck == pytest.approx(0.3, rel=0.1)
    assert d.cv_rms_coulomb_viscous > 1.2 * d.cv_rms_stribeck
    assert d.low_reduction > d.reduction          # the gain sits at low speed


def test_no_stribeck_in_the_data_means_no_gain(tmp_path):
    d = fm.analyse_friction_map(synthetic(tmp_path, level=0.0)).main
    assert abs(d.reduction) < 0.02
    assert d.coulomb_viscous.coulomb_n == pytest.approx(5.0, rel=0.05)
    assert d.coulomb_viscous.viscous_n_s_per_m == pytest.approx(20.0, rel=0.05)


def test_generic_csv_needs_its_columns(tmp_path):
    path = tmp_path / "g.csv"
    path.write_text("t,speed,force\n0,0,0\n")
    with pytest.raises(ModelCheckInputError, match="missing column.*v"):
        fm.load_friction_data([path])


def test_real_rack_and_pinion_data():
    samples = fm.load_friction_data([REAL])
    result = fm.analyse_friction_map(samples)
    assert [d.direction for d in result.directions] == ["positive"]      # one direction only (README)
    d = result.main
    assert 0.4 < d.speed_range[1] < 0.8
    # physical maps: friction positive and rising with speed
    assert d.coulomb_viscous.coulomb_n > 0 and d.coulomb_viscous.viscous_n_s_per_m > 0
    # the scan covers the published 4 ms clock offset and reports the same numbers there
    at_published = [r for r in result.clock_scan if abs(r[0] - 0.004) < 1e-9]
    assert at_published and at_published[0][1] == pytest.approx(d.cv_rms_coulomb_viscous)


@pytest.fixture(scope="module")
def real_result():
    return fm.analyse_friction_map(fm.load_friction_data([REAL]), scan_clock=False)


def test_the_published_fit_scored_on_the_same_samples_loses_to_the_suites_map(real_result):
    dyn, main = real_result.dynamics, real_result.main
    # The original authors' parameters, not refitted, on the same calibrated moving samples.
    assert dyn.published_rms_n > main.cv_rms_coulomb_viscous
    assert dyn.published_gauss_rms_n > main.cv_rms_coulomb_viscous


def test_a_moving_mass_error_explains_the_speeding_up_slowing_down_difference(real_result):
    dyn, main = real_result.dynamics, real_result.main
    assert main.phase_gap_n > 2.0                       # the two branches of the static map
    assert dyn.inertia_rms_n < main.cv_rms_coulomb_viscous      # cross-validated
    assert abs(dyn.gap_inertia_n) < 0.25 * abs(dyn.gap_cv_n)
    # A lag on the load-cell path does not: its best lag is (near) zero and leaves the gap.
    assert dyn.lag_s <= 0.002 and abs(dyn.gap_lag_n) > 0.75 * abs(dyn.gap_cv_n)


def test_a_planted_mass_error_is_recovered(tmp_path):
    """force = friction + (m + dm) a analysed with m: the inertia model finds dm."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 2.0, 0.001)
    v = 0.4 * np.sin(np.pi * t / 2.0) ** 2
    a = np.gradient(v, t)
    force = 5.0 + 20.0 * v + (12.0 + 0.8) * a + rng.normal(0.0, 0.3, t.size)
    path = tmp_path / "f.csv"
    np.savetxt(path, np.column_stack([t, v, force]), delimiter=",", header="t,v,force", comments="")
    dyn = fm.analyse_dynamics(fm.load_friction_data([path], mass_kg=12.0), 1)
    assert dyn.inertia_dm_kg == pytest.approx(0.8, rel=0.1)
    assert dyn.inertia_rms_n == pytest.approx(0.3, rel=0.15)
