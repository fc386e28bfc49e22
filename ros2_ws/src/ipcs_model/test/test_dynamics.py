"""The nonlinear rig model (ipcs_model.dynamics) against independent oracles: a numerical
Euler-Lagrange on the Lagrangian, eq. (13), Table V, the energy balance and the printed eq. (1)."""

import math
from dataclasses import replace

import numpy as np
import pytest

from ipcs_model import dynamics
from ipcs_model.linear import linear_axis_model, open_loop_poles, position_zeros
from ipcs_model.params import default_params_path, load_rig_params


@pytest.fixture(scope="module")
def params():
    return load_rig_params()


def rod_direction(theta, phi):
    return np.array([math.sin(theta) * math.cos(phi), math.sin(phi), math.cos(theta) * math.cos(phi)])


def lagrangian(params, q, qd, gravity):
    """L = T - V written from the body positions, with u_dot by central differences of u."""
    x, y, th, ph = q
    e = 1e-6
    ud = ((rod_direction(th + e, ph) - rod_direction(th - e, ph)) / (2 * e) * qd[2]
          + (rod_direction(th, ph + e) - rod_direction(th, ph - e)) / (2 * e) * qd[3])
    k0x, k0y, k1, k2 = params.k0("x"), params.k0("y"), params.k1, params.k2
    kinetic = (0.5 * k0x * qd[0] ** 2 + 0.5 * k0y * qd[1] ** 2 + k1 * (qd[0] * ud[0] + qd[1] * ud[1])
               + 0.5 * k2 * (math.cos(ph) ** 2 * qd[2] ** 2 + qd[3] ** 2))
    g = np.asarray(gravity)
    potential = -k0x * g[0] * x - k0y * g[1] * y - k1 * g @ rod_direction(th, ph)
    return kinetic - potential


def euler_lagrange_accelerations(params, q, qd, generalised, gravity):
    """Solve d/dt dL/dqd - dL/dq = Q numerically (second differences of L)."""
    h = 1e-3
    eye = np.eye(4)

    def dl_dqd(q_, qd_):
        return np.array([(lagrangian(params, q_, qd_ + h * e, gravity) - lagrangian(params, q_, qd_ - h * e, gravity))
                         / (2 * h) for e in eye])

    mass = np.array([(dl_dqd(q, qd + h * e) - dl_dqd(q, qd - h * e)) / (2 * h) for e in eye])
    mixed = sum((dl_dqd(q + h * e, qd) - dl_dqd(q - h * e, qd)) / (2 * h) * qd[i] for i, e in enumerate(eye))
    dl_dq = np.array([(lagrangian(params, q + h * e, qd, gravity) - lagrangian(params, q - h * e, qd, gravity))
                      / (2 * h) for e in eye])
    return np.linalg.solve(mass, generalised + dl_dq - mixed)


@pytest.mark.parametrize("incline", [(0.0, 0.0), (math.radians(10.0), 0.0), (0.2, -0.3)])
def test_accelerations_follow_from_the_lagrangian(params, incline):
    rng = np.random.default_rng(7)
    gravity = dynamics.inclined_gravity(params.gravity_m_s2, *incline)
    for _ in range(4):
        q, qd = rng.uniform(-0.35, 0.35, 4), rng.uniform(-2.0, 2.0, 4)
        force, friction, tau = rng.uniform(-5, 5, 2), rng.uniform(-1, 1, 2), rng.uniform(-0.01, 0.01, 2)
        generalised = np.array([force[0] - friction[0], force[1] - friction[1], -tau[0], -tau[1]])
        expected = euler_lagrange_accelerations(params, q, qd, generalised, gravity)
        got = dynamics.accelerations(params, np.concatenate([q, qd]), force, friction, tau, gravity)
        np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)


def test_mass_matrix_is_symmetric_positive_definite_and_consistent_with_bias(params):
    rng = np.random.default_rng(3)
    for _ in range(5):
        s = np.concatenate([rng.uniform(-0.3, 0.3, 4), rng.uniform(-1, 1, 4)])
        m = dynamics.mass_matrix(params, s[:4])
        np.testing.assert_allclose(m, m.T)
        assert np.all(np.linalg.eigvalsh(m) > 0)
        force = rng.uniform(-3, 3, 2)
        qdd = dynamics.accelerations(params, s, force)
        np.testing.assert_allclose(m @ qdd + dynamics.bias_terms(params, s), [force[0], force[1], 0, 0], atol=1e-12)


def test_energy_changes_at_the_power_of_the_applied_forces(params):
    """dE/dt = Q . qd along the model's own accelerations (an energy/acceleration consistency check)."""
    rng = np.random.default_rng(11)
    for _ in range(5):
        s = np.concatenate([rng.uniform(-0.3, 0.3, 4), rng.uniform(-1, 1, 4)])
        force, friction, tau = rng.uniform(-4, 4, 2), rng.uniform(-1, 1, 2), rng.uniform(-0.01, 0.01, 2)
        qdd = dynamics.accelerations(params, s, force, friction, tau)
        h = 1e-6
        ds = np.concatenate([s[4:], qdd])
        power = (dynamics.energy(params, s + h * ds) - dynamics.energy(params, s - h * ds)) / (2 * h)
        expected = (force - friction) @ s[4:6] - tau @ s[6:8]
        assert power == pytest.approx(expected, rel=1e-6, abs=1e-9)


def test_jacobian_at_upright_is_eq_13(params):
    """Finite-difference linearisation of the nonlinear model equals A, B, E of eq. (13), and decouples."""
    zero = np.zeros(8)
    h = 1e-6
    for axis, pos, ang, f_index in (("x", 0, 2, 0), ("y", 1, 3, 1)):
        lin = linear_axis_model(params, axis)
        rows = (pos, ang)  # accelerations of this axis's cart and angle
        for col, a_col in ((ang, 2), (ang + 4, 3), (pos + 4, 1), (pos, 0)):
            d = np.zeros(8)
            d[col] = h
            slope = dynamics.accelerations(params, zero + d, (0, 0)) - dynamics.accelerations(params, zero - d, (0, 0))
            slope /= 2 * h
            assert slope[rows[0]] == pytest.approx(lin.A[1, a_col], abs=1e-6)
            assert slope[rows[1]] == pytest.approx(lin.A[3, a_col], abs=1e-6)
            other = [i for i in range(4) if i not in rows]
            np.testing.assert_allclose(slope[other], 0.0, atol=1e-6)
        unit = np.zeros(2)
        unit[f_index] = 1.0
        by_force = dynamics.accelerations(params, zero, unit) - dynamics.accelerations(params, zero, (0, 0))
        by_torque = dynamics.accelerations(params, zero, (0, 0), (0, 0), unit)
        assert by_force[rows[0]] == pytest.approx(lin.B[1, 0], rel=1e-9)
        assert by_force[rows[1]] == pytest.approx(lin.B[3, 0], rel=1e-9)
        assert by_torque[rows[0]] == pytest.approx(lin.E[1, 0], rel=1e-9)
        assert by_torque[rows[1]] == pytest.approx(lin.E[3, 0], rel=1e-9)


def test_table_v_poles_and_zeros_for_the_250g_head(params):
    """Table V, first row: poles (0 0 +-5.07) X, (0 0 +-4.94) Y; zeros +-4.9 (printed to its digits)."""
    for axis, printed in (("x", 5.07), ("y", 4.94)):
        poles = open_loop_poles(params, axis)
        np.testing.assert_allclose(np.abs(poles.imag), 0.0, atol=1e-9)
        assert sorted(np.round(poles.real, 2)) == [-printed, 0.0, 0.0, printed]
    assert np.round(position_zeros(params), 1).tolist() == [-4.9, 4.9]


def test_table_v_50g_row_does_not_follow_from_the_head_alone(params):
    """docs/model.md: with the paper's rod no J1 >= 0 gets the printed zero +-10.38 (J1 = 0 is the best case)."""
    variant = load_rig_params(default_params_path().parent / "head_50g_8cm.yaml")
    best = variant.with_changes(pendulum=replace(variant.pendulum, head_inertia_kg_m2=0.0))
    assert position_zeros(best)[1] < 10.38 - 2.0
    assert max(open_loop_poles(variant, "x").real) < 10.49 - 2.0


def test_table_v_50g_row_matches_a_half_length_rod(params):
    """The reading docs/model.md offers: 50 g point head at 8 cm, the rod halved (25 g, 16.75 cm long)."""
    variant = load_rig_params(default_params_path().parent / "head_50g_8cm.yaml")
    half_rod = replace(variant.pendulum, head_inertia_kg_m2=0.0, rod_mass_kg=0.025, rod_half_length_m=0.08375,
                       rod_inertia_kg_m2=0.025 * 0.1675 ** 2 / 12.0)
    p = variant.with_changes(pendulum=half_rod)
    assert round(max(open_loop_poles(p, "x").real), 1) == pytest.approx(10.5, abs=0.05)  # printed 10.49
    assert round(max(open_loop_poles(p, "y").real), 1) == pytest.approx(10.4, abs=0.05)  # printed 10.4
    assert round(position_zeros(p)[1], 1) == pytest.approx(10.4, abs=0.05)  # printed 10.38


def test_printed_eq_1_x_rows_agree_except_the_documented_typos(params):
    """With Fy - fy = 0 and tau = 0 the printed X rows equal the derived ones exactly; c1's extra
    sin(phi) shows up only through Fy, the theta row's tau_theta lacks 1/cos(phi)."""
    a = math.radians(12.0)
    s = [0.0, 0.0, a, -a, 0.1, 0.1, 1.0, -1.0]
    ours = dynamics.accelerations(params, s, (2.0, 0.0))
    printed = dynamics.paper_printed_accelerations(params, s, (2.0, 0.0))
    np.testing.assert_allclose(printed[[0, 2]], ours[[0, 2]], rtol=1e-12)
    # c1: the Fy coupling into x is off by the factor sin(phi).
    fy = 1.0
    ours_fy = dynamics.accelerations(params, s, (0.0, fy)) - dynamics.accelerations(params, s, (0.0, 0.0))
    printed_fy = (dynamics.paper_printed_accelerations(params, s, (0.0, fy))
                  - dynamics.paper_printed_accelerations(params, s, (0.0, 0.0)))
    assert printed_fy[0] == pytest.approx(ours_fy[0] * math.sin(-a), rel=1e-9)
    # tau_theta enters thetadd directly as -tau/(k2 cos^2 phi) here, -tau/(k2 cos phi) in print.
    tau = 1e-3
    ours_tau = dynamics.accelerations(params, s, (2.0, 0.0), (0, 0), (tau, 0.0)) - ours
    printed_tau = dynamics.paper_printed_accelerations(params, s, (2.0, 0.0), (0, 0), (tau, 0.0)) - printed
    assert printed_tau[0] == pytest.approx(ours_tau[0], rel=1e-9)
    cp = math.cos(a)
    assert printed_tau[2] - ours_tau[2] == pytest.approx(tau * (1.0 / cp - 1.0) / (params.k2 * cp), rel=1e-6)


def test_printed_eq_1_y_rows_agree_only_near_upright(params):
    """The printed Y rows are the X rows with (x, theta) <-> (y, phi), which is not a symmetry of the
    universal joint: equal to first order at upright, measurably different at 12 deg with rates."""
    small = [0.0, 0.0, 1e-4, -1e-4, 0.0, 0.0, 1e-4, 1e-4]
    np.testing.assert_allclose(dynamics.paper_printed_accelerations(params, small, (1.0, 1.0)),
                               dynamics.accelerations(params, small, (1.0, 1.0)), rtol=1e-5, atol=1e-9)
    a = math.radians(12.0)
    s = [0.0, 0.0, a, -a, 0.0, 0.0, 1.0, -1.0]
    ours = dynamics.accelerations(params, s, (2.0, 0.0))
    printed = dynamics.paper_printed_accelerations(params, s, (2.0, 0.0))
    assert abs(printed[3] - ours[3]) > 0.05 * abs(ours[3])


def test_held_accelerations_hold_and_report_the_holding_force(params):
    m = dynamics.LumpedMasses.of(params)
    g = dynamics.level_gravity(params)
    s = [0.01, 0.0, 0.1, -0.05, 0.0, 0.2, 0.5, -0.3]
    free = dynamics.free_accelerations(m, s, 1.0, -0.5, 0.0, 0.0, g)
    qdd, lam = dynamics.held_accelerations(m, s, 1.0, -0.5, 0.0, 0.0, g, (False,) * 4)
    np.testing.assert_allclose(qdd, free, rtol=1e-12)
    assert lam == [0.0] * 4
    for held in ((True, False, False, False), (False, True, True, False), (True, True, True, True)):
        qdd, lam = dynamics.held_accelerations(m, s, 1.0, -0.5, 0.0, 0.0, g, held)
        extra = [lam[i] for i in range(4)]
        check = dynamics.free_accelerations(m, s, 1.0 + extra[0], -0.5 + extra[1], extra[2], extra[3], g)
        np.testing.assert_allclose(check, qdd, atol=1e-10)
        assert all(qdd[i] == 0.0 for i in range(4) if held[i])


def test_inclined_gravity_is_g_long_and_points_down_the_slope():
    g = dynamics.inclined_gravity(9.81, math.radians(10.0))
    assert np.linalg.norm(g) == pytest.approx(9.81)
    assert g[0] == pytest.approx(-9.81 * math.sin(math.radians(10.0)))
    assert g[1] == 0.0 and g[2] < 0.0
    assert np.linalg.norm(dynamics.inclined_gravity(9.81, 0.3, -0.2)) == pytest.approx(9.81)


def test_bad_inputs_are_rejected_with_a_reason(params):
    with pytest.raises(ValueError, match="8 values"):
        dynamics.accelerations(params, [0.0] * 7, (0, 0))
    with pytest.raises(ValueError, match="finite"):
        dynamics.accelerations(params, [math.nan] + [0.0] * 7, (0, 0))
    with pytest.raises(ValueError, match="force_xy"):
        dynamics.accelerations(params, [0.0] * 8, (1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="singular"):
        dynamics.accelerations(params, [0, 0, 0, math.pi / 2, 0, 0, 0, 0], (0, 0))
    with pytest.raises(ValueError, match="incline"):
        dynamics.inclined_gravity(9.81, math.inf)


def test_the_many_state_forms_give_the_one_state_mass_matrices_and_free_accelerations(params):
    """mass_matrices_of and unforced_rhs_of_states (the model check's vectorised path) against the scalar path."""
    rng = np.random.default_rng(7)
    states = np.column_stack([rng.uniform(-0.1, 0.1, (50, 2)), rng.uniform(-0.5, 0.5, (50, 2)),
                              rng.uniform(-0.3, 0.3, (50, 2)), rng.uniform(-3.0, 3.0, (50, 2))])
    m = dynamics.LumpedMasses.of(params)
    g = dynamics.level_gravity(params)
    mats = dynamics.mass_matrices_of(m, states[:, 2], states[:, 3])
    free = np.einsum("nij,nj->ni", np.linalg.inv(mats), dynamics.unforced_rhs_of_states(m, states, g))
    for k, s in enumerate(states.tolist()):
        assert np.array_equal(mats[k], dynamics.mass_matrix_of(m, s[2], s[3]))
        assert np.allclose(free[k], dynamics.free_accelerations(m, s, 0.0, 0.0, 0.0, 0.0, g), rtol=1e-11, atol=1e-13)


def test_the_angle_force_response_is_the_affine_map_that_free_accelerations_follows(params):
    """angle_force_response (the FL law's one-pass model) against free_accelerations at zero and unit forces."""
    rng = np.random.default_rng(11)
    m = dynamics.LumpedMasses.of(params)
    for g in (dynamics.level_gravity(params), dynamics.inclined_gravity(9.81, 0.05, -0.03)):
        for _ in range(50):
            s = [*rng.uniform(-0.1, 0.1, 2), *rng.uniform(-0.4, 0.4, 2), *rng.uniform(-0.5, 0.5, 2),
                 *rng.uniform(-3.0, 3.0, 2)]
            qt, qp = rng.uniform(-1e-3, 1e-3, 2)
            (t0, p0), ((tx, ty), (px, py)) = dynamics.angle_force_response(m, s, qt, qp, g)
            base = dynamics.free_accelerations(m, s, 0.0, 0.0, qt, qp, g)
            assert (t0, p0) == (base[2], base[3])
            for force, (dt, dp) in (((1.0, 0.0), (tx, px)), ((0.0, 1.0), (ty, py)), ((-7.0, 0.0), (-7 * tx, -7 * px))):
                pushed = dynamics.free_accelerations(m, s, force[0], force[1], qt, qp, g)
                assert pushed[2] - base[2] == pytest.approx(dt, rel=1e-9, abs=1e-12)
                assert pushed[3] - base[3] == pytest.approx(dp, rel=1e-9, abs=1e-12)
