"""The simulated rig (ipcs_sim.plant, scenario, simulate) against physics worked out independently here."""

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from ipcs_model import dynamics
from ipcs_model.actuator import force_to_code, volts_to_code
from ipcs_model.params import load_rig_params, rig_params_from_mapping, rig_params_to_mapping
from ipcs_model.sensors import cart_metres_per_count, si_to_counts
from ipcs_sim.plant import RigPlant
from ipcs_sim.scenario import CartForce, HeadImpulse, Inclination, Scenario
from ipcs_sim.simulate import ReferenceLqr, simulate

STOP = math.radians(18.0)


@pytest.fixture(scope="module")
def params():
    return load_rig_params()


def frictionless(params):
    d = rig_params_to_mapping(params)
    for axis in ("x", "y"):
        for branch in ("positive", "negative"):
            d["cart"][axis]["friction"][branch].update(coulomb_n=0.0, stiction_n=0.0, viscous_n_s_per_m=0.0)
    d["pendulum"]["joint_coulomb_n"] = {"theta": 0.0, "phi": 0.0}
    d["pendulum"]["joint_viscous_kg_per_s"] = {"theta": 0.0, "phi": 0.0}
    return rig_params_from_mapping(d)


def with_imperfections(params, **changes):
    return params.with_changes(imperfections=replace(params.imperfections, **changes))


def on_stop(theta=-STOP):
    return [0.0, 0.0, theta, 0.0, 0.0, 0.0, 0.0, 0.0]


class Lqr(ReferenceLqr):
    """The reference balancer, also reporting what `simulate` records as info."""

    last_info = None

    def step(self, t, state, setpoint):
        forces = super().step(t, state, setpoint)
        self.last_info = {"angle_error": float(state[2]), "setpoint_x": setpoint[0], "pair": (t, -t)}
        return forces


def run(plant, codes, n):
    out = []
    for _ in range(n):
        plant.step(codes)
        out.append(plant.state)
    return np.array(out)


# ---------------------------------------------------------------- stiction, stops, table ends

@pytest.mark.parametrize("axis", [0, 1])
@pytest.mark.parametrize("direction", [1, -1])
def test_stiction_holds_below_breakaway_and_lets_go_above(params, axis, direction):
    name = "xy"[axis]
    branch = params.cart[name].friction.positive if direction > 0 else params.cart[name].friction.negative
    for factor, moves in ((0.95, False), (1.05, True)):
        plant = RigPlant(params)
        start = plant.reset(on_stop())
        codes = [0, 0]
        codes[axis] = force_to_code(params, name, direction * factor * branch.stiction_n)
        states = run(plant, tuple(codes), 250)
        if moves:
            assert states[-1][axis] * direction > 10 * cart_metres_per_count(params)
        else:
            assert np.all(states == np.array(on_stop()))
            assert plant.counts == start


def test_rod_resting_on_its_stop_stays_and_the_cart_does_not_creep(params):
    plant = RigPlant(params)
    start = [0.0, 0.0, STOP, -STOP, 0.0, 0.0, 0.0, 0.0]
    first = plant.reset(start)
    states = run(plant, (0, 0), 2500)
    assert np.all(states == np.array(start))
    assert plant.counts == first == si_to_counts(params, start[:4])
    assert plant.held == (True, True, True, True)


def test_a_falling_rod_lands_on_the_stop_and_everything_comes_to_rest(params):
    plant = RigPlant(params)
    plant.reset([0.0, 0.0, 0.02, -0.01, 0.0, 0.0, 0.0, 0.0])
    run(plant, (0, 0), 1500)
    s = plant.state
    assert s[2] == pytest.approx(STOP, abs=1e-12)  # it fell toward +theta and lies on the stop
    rest = run(plant, (0, 0), 500)
    assert np.all(rest == rest[0])  # no creep over the last second
    assert np.all(rest[:, 4:] == 0.0)


def test_a_partially_elastic_stop_bounces_then_catches(params):
    plant = RigPlant(params, stop_restitution=0.5)
    plant.reset([0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    states = run(plant, (0, 0), 1000)
    rate = states[:, 6]
    assert rate.min() < -0.5  # it fell toward +theta, so a negative rate is a rebound
    assert states[-1, 2] == pytest.approx(STOP, abs=1e-12) and rate[-1] == 0.0  # and in the end it is caught
    inelastic = RigPlant(params)
    inelastic.reset([0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert run(inelastic, (0, 0), 1000)[:, 6].min() == 0.0


def test_the_table_ends_stop_the_cart(params):
    plant = RigPlant(params)
    plant.reset(on_stop())
    states = run(plant, (volts_to_code(params, -10.0), 0), 1500)
    half = 0.5 * params.hardware.table_travel_m
    assert states[:, 0].min() > -half - 0.01
    assert states[-1, 0] < -half + 1e-3 and abs(states[-1, 4]) < 1e-3


# ---------------------------------------------------------------- integration accuracy

def stick_slip(params, substeps, n=1000):
    plant = RigPlant(params, substeps=substeps)
    plant.reset(on_stop())
    out = []
    for k in range(n):
        v = 1.5 * math.sin(2.0 * math.pi * k / 500.0)
        plant.step((volts_to_code(params, v), volts_to_code(params, 0.8 * v)))
        out.append(plant.state)
    return np.array(out)


def test_step_halving_converges_through_stick_slip(params):
    reference = stick_slip(params, 16)
    errors = [np.max(np.abs(stick_slip(params, n)[:, :2] - reference[:, :2])) for n in (1, 4)]
    assert errors[0] < 0.1 * cart_metres_per_count(params)  # the default step is good to a tenth of a count
    assert errors[1] < 0.5 * errors[0]
    assert np.ptp(reference[:, 0]) > 0.01  # it did move (and stuck: the drive reverses every half second)


def test_frictionless_energy_is_conserved_over_10_s(params):
    """A hanging pendulum (table upside down) on frictionless carts, zero net momentum."""
    p = frictionless(params)
    plant = RigPlant(p)
    plant.set_inclination(math.pi, 0.0)
    th, ph, td, pd = math.radians(8.0), math.radians(-5.0), 0.2, 0.3
    xd = -p.k1 * (math.cos(th) * math.cos(ph) * td - math.sin(th) * math.sin(ph) * pd) / p.k0("x")
    yd = -p.k1 * math.cos(ph) * pd / p.k0("y")
    start = [0.0, 0.0, th, ph, xd, yd, td, pd]
    plant.reset(start)
    e0 = dynamics.energy(p, start, plant.gravity_xyz)
    states = run(plant, (0, 0), 5000)
    drift = max(abs(dynamics.energy(p, s, plant.gravity_xyz) - e0) for s in states[::50])
    assert drift < 1e-9 * abs(e0)
    assert np.ptp(states[:, 2]) > math.radians(10)  # it really swung


def test_sliding_phase_matches_an_independent_ode_solver(params):
    """Cart pushed hard (never reverses) with the rod free: compare with scipy on the same equations."""
    force = 12.0
    code = force_to_code(params, "x", force)
    applied = code * 10.0 / 32767 * params.cart["x"].servo_gain_n_per_v
    start = [0.0, 0.0, -0.05, 0.02, 0.05, 0.0, 0.0, 0.0]
    plant = RigPlant(params)
    plant.reset(start)
    states = run(plant, (code, 0), 100)
    b = params.cart["x"].friction.positive
    cv_t = params.pendulum.joint_viscous_kg_per_s["theta"] * params.pendulum.joint_radius_m ** 2
    cv_p = params.pendulum.joint_viscous_kg_per_s["phi"] * params.pendulum.joint_radius_m ** 2
    cc = params.pendulum.joint_coulomb_n["theta"] * params.pendulum.joint_radius_m

    def rhs(t, s):
        f = b.coulomb_n + (b.stiction_n - b.coulomb_n) * math.exp(-s[4] / b.stribeck_velocity_m_s) \
            + b.viscous_n_s_per_m * s[4]
        tau = (cv_t * s[6] + cc * np.sign(s[6]), cv_p * s[7] + cc * np.sign(s[7]))
        return np.concatenate([s[4:], dynamics.accelerations(params, s, (applied, 0.0), (f, 0.0), tau)])

    # Y stays stuck: the rod's reaction on it stays below its stiction (checked by the plant itself).
    assert np.all(states[:, 1] == 0.0)
    sol = scipy.integrate.solve_ivp(lambda t, s: np.concatenate([rhs(t, s)[:1], [0.0], rhs(t, s)[2:5], [0.0],
                                                                 rhs(t, s)[6:]]),
                                    (0, 0.2), start, t_eval=np.arange(1, 101) * 0.002, rtol=1e-11, atol=1e-13,
                                    method="DOP853")
    np.testing.assert_allclose(states[:, 0], sol.y[0], atol=5e-8)
    np.testing.assert_allclose(states[:, 2], sol.y[2], atol=2e-6)  # 0.2 % of a count after 0.2 s at 1.7 rad/s


def test_constant_voltage_accelerates_the_cart_as_a_rigid_body(params):
    """Rod pressed on its stop: cart and rod move as one mass k0x, k0x xdd = F - f(v) (eq. (7))."""
    volts = 2.0
    code = volts_to_code(params, volts)
    force = code * 10.0 / 32767 * params.cart["x"].servo_gain_n_per_v
    plant = RigPlant(params)
    plant.reset(on_stop(-STOP))
    states = run(plant, (code, 0), 250)
    b, k0 = params.cart["x"].friction.positive, params.k0("x")

    def xdd(t, s):
        v = s[1]
        return [v, (force - b.coulomb_n - (b.stiction_n - b.coulomb_n) * math.exp(-v / b.stribeck_velocity_m_s)
                    - b.viscous_n_s_per_m * v) / k0]

    sol = scipy.integrate.solve_ivp(xdd, (0, 0.5), [0.0, 0.0], t_eval=np.arange(1, 251) * 0.002, rtol=1e-11,
                                    atol=1e-14)
    np.testing.assert_allclose(states[:, 0], sol.y[0], atol=1e-8)
    np.testing.assert_allclose(states[:, 4], sol.y[1], atol=1e-7)
    assert np.all(states[:, 2] == -STOP)
    # Past the first millisecond the Stribeck term is gone: a first-order lag to (F - Tc)/Td.
    terminal, lag = (force - b.coulomb_n) / b.viscous_n_s_per_m, k0 / b.viscous_n_s_per_m
    assert states[-1, 4] == pytest.approx(terminal * (1.0 - math.exp(-0.5 / lag)), rel=0.01)


def test_inclined_table_slides_the_cart_downhill_as_predicted(params):
    alpha = math.radians(10.0)
    plant = RigPlant(params)
    plant.set_inclination(alpha, 0.0)
    plant.reset(on_stop(-STOP))
    states = run(plant, (0, 0), 100)
    b, k0, g = params.cart["x"].friction.negative, params.k0("x"), params.gravity_m_s2

    def xdd(t, s):
        speed = -s[1]
        return [s[1], (-k0 * g * math.sin(alpha) + b.coulomb_n + (b.stiction_n - b.coulomb_n)
                       * math.exp(-speed / b.stribeck_velocity_m_s) + b.viscous_n_s_per_m * speed) / k0]

    sol = scipy.integrate.solve_ivp(xdd, (0, 0.2), [0.0, 0.0], t_eval=np.arange(1, 101) * 0.002, rtol=1e-11,
                                    atol=1e-14)
    np.testing.assert_allclose(states[:, 0], sol.y[0], atol=1e-8)
    assert np.all(states[:, 2] == -STOP)


# ---------------------------------------------------------------- disturbances

def test_head_impulse_changes_the_momentum_by_the_impulse(params):
    plant = RigPlant(params)
    plant.reset([0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0])
    plant.step((0, 0))

    def momentum(s):
        th, ph, td, pd = s[2], s[3], s[6], s[7]
        ud_x = math.cos(th) * math.cos(ph) * td - math.sin(th) * math.sin(ph) * pd
        return np.array([params.k0("x") * s[4] + params.k1 * ud_x,
                         params.k0("y") * s[5] + params.k1 * math.cos(ph) * pd])

    before = momentum(plant.state)
    plant.apply_head_impulse((0.02, -0.01))
    np.testing.assert_allclose(momentum(plant.state) - before, [0.02, -0.01], atol=1e-12)
    assert plant.state[6] > 0.1 and plant.state[7] < -0.05  # the head was knocked toward +x and -y


def test_cart_force_acts_for_its_duration(params):
    plant = RigPlant(params)
    plant.reset(on_stop())
    plant.set_cart_force((3.0, 0.0), duration_s=0.1)
    states = run(plant, (0, 0), 400)
    speed = states[:, 4]
    assert speed[49] > 0.05  # pushed for 50 samples
    assert np.all(np.diff(speed[51:]) <= 0)  # then only friction: it slows down and sticks
    assert speed[-1] == 0.0


def test_whole_sample_input_delay_shifts_the_response(params):
    delayed = RigPlant(with_imperfections(params, input_delay_s=3 * params.sample_time_s))
    prompt = RigPlant(params)
    a, b = [], []
    for plant, out in ((delayed, a), (prompt, b)):
        plant.reset(on_stop())
        for k in range(60):
            plant.step((volts_to_code(params, 2.0 if k >= 5 else 0.0), 0))
            out.append(plant.state)
    np.testing.assert_array_equal(np.array(a)[3:], np.array(b)[:-3])


def test_fractional_delay_lies_between_the_whole_ones(params):
    x = {}
    for d in (2.0, 2.5, 3.0):
        plant = RigPlant(with_imperfections(params, input_delay_s=d * params.sample_time_s))
        plant.reset(on_stop())
        run(plant, (volts_to_code(params, 3.0), 0), 30)
        x[d] = plant.state[0]
    assert x[3.0] < x[2.5] < x[2.0]


def test_encoder_offsets_dac_offset_and_dead_zone(params):
    offsets = {"theta": 0.002, "phi": -0.001}
    plant = RigPlant(with_imperfections(params, encoder_offset_rad=offsets))
    counts = plant.reset(on_stop(-STOP))
    assert counts[2:] == si_to_counts(params, [0, 0, -STOP + 0.002, -0.001])[2:]

    x_off = replace(params.imperfections.x, dac_offset_v=0.5)
    plant = RigPlant(with_imperfections(params, x=x_off))
    plant.reset(on_stop())
    assert run(plant, (0, 0), 100)[-1, 0] > 1e-3  # 0.5 V * 2.3 N/V > stiction: it drifts with zero code

    x_dz = replace(params.imperfections.x, dac_deadzone_v=1.0)
    plant = RigPlant(with_imperfections(params, x=x_dz))
    plant.reset(on_stop())
    assert run(plant, (volts_to_code(params, 0.9), 0), 100)[-1, 0] == 0.0


def test_servo_gain_ratio_scales_the_push(params):
    speeds = []
    for ratio in (1.0, 1.5):
        plant = RigPlant(with_imperfections(params, x=replace(params.imperfections.x, servo_gain_ratio=ratio)))
        plant.reset(on_stop(-STOP))
        speeds.append(run(plant, (volts_to_code(params, 2.0), 0), 5)[-1, 4])
    b, k0 = params.cart["x"].friction.positive, params.k0("x")
    force = volts_to_code(params, 2.0) * 10 / 32767 * 2.3
    # Early on xdd ~ (F - Ts)/k0: the speed ratio follows the net-force ratio.
    assert speeds[1] / speeds[0] == pytest.approx((1.5 * force - b.stiction_n) / (force - b.stiction_n), rel=0.05)
    assert k0 > 0


def test_cable_spring_gives_the_rigid_body_period(params):
    k = 200.0
    p = frictionless(params)
    p = with_imperfections(p, x=replace(p.imperfections.x, cable_spring_n_per_m=k))
    plant = RigPlant(p)
    plant.reset([0.05, 0.0, -STOP, 0.0, 0.0, 0.0, 0.0, 0.0])
    x = run(plant, (0, 0), 1500)[:, 0]
    crossings = np.nonzero(np.diff(np.sign(x)) > 0)[0]
    period = np.mean(np.diff(crossings)) * p.sample_time_s
    assert period == pytest.approx(2 * math.pi * math.sqrt(p.k0("x") / k), rel=0.01)


def test_cogging_below_stiction_cannot_move_a_resting_cart(params):
    x_cog = replace(params.imperfections.x, cogging_amplitude_n=0.4, cogging_period_m=0.004)
    plant = RigPlant(with_imperfections(params, x=x_cog))
    plant.reset([0.001, 0.0, -STOP, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert np.all(run(plant, (0, 0), 200)[:, 0] == 0.001)
    x_cog = replace(x_cog, cogging_amplitude_n=2.0)
    plant = RigPlant(with_imperfections(params, x=x_cog))
    plant.reset([0.001, 0.0, -STOP, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert run(plant, (0, 0), 200)[-1, 0] < 0.001  # pulled toward the detent at x = 0


def test_backlash_shows_in_the_motor_encoder(params):
    b = 20e-6
    plant = RigPlant(with_imperfections(params, x=replace(params.imperfections.x, backlash_m=b)))
    plant.reset(on_stop())
    small = volts_to_code(params, 0.1)  # below stiction: the cart stays, the motor crosses the gap
    forward = plant.step((small, 0))[0]
    backward = plant.step((-small, 0))[0]
    assert forward - backward == round(b / cart_metres_per_count(params))
    assert plant.state[0] == 0.0


# ---------------------------------------------------------------- API behaviour

def test_reproducible_for_a_seed(params):
    def counts(seed):
        plant = RigPlant(params, seed=seed, encoder_noise_counts=0.7)
        plant.reset([0.0, 0.0, 0.02, -0.01, 0.0, 0.0, 0.0, 0.0])
        return [plant.step((100, -50)) for _ in range(200)]

    assert counts(3) == counts(3)
    assert counts(3) != counts(4)
    quiet = RigPlant(params)
    quiet.reset([0.0, 0.0, 0.02, -0.01, 0.0, 0.0, 0.0, 0.0])
    for _ in range(50):
        c = quiet.step((100, -50))
        assert c == si_to_counts(params, quiet.state[:4])  # no noise beyond quantisation by default
    assert quiet.time == pytest.approx(50 * params.sample_time_s)


def test_bad_inputs_are_rejected(params):
    plant = RigPlant(params)
    with pytest.raises(ValueError, match="mechanical stop"):
        plant.reset([0, 0, math.radians(19), 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="off the table"):
        plant.reset([0.2, 0, 0, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="8 finite"):
        plant.reset([0.0] * 7)
    with pytest.raises(ValueError, match="DAC code"):
        plant.step((40000, 0))
    with pytest.raises(ValueError, match="2 DAC codes"):
        plant.step((1, 2, 3))
    with pytest.raises(ValueError, match="substeps"):
        RigPlant(params, substeps=0)
    with pytest.raises(ValueError, match="head impulse"):
        plant.apply_head_impulse((1.0,))
    assert plant.step((np.int16(5), np.int64(-5))) is not None


# ---------------------------------------------------------------- closed loop

def test_simulate_balances_applies_events_on_time_and_records_everything(params):
    start = (0.0, 0.0, 0.03, -0.02, 0.0, 0.0, 0.0, 0.0)
    schedule = ((0.0, (0.0, 0.0)), (1.5, (0.02, -0.01)))
    knocked = Scenario(params=params, initial_state=start, setpoints=schedule,
                       events=(HeadImpulse(1.0, (0.01, 0.0)), CartForce(2.0, (0.0, 3.0), 0.2)))
    quiet = Scenario(params=params, initial_state=start, setpoints=schedule,
                     events=(CartForce(2.0, (0.0, 3.0), 0.2),))
    unforced = Scenario(params=params, initial_state=start, setpoints=schedule)
    result = simulate(Lqr(params), knocked, 3.0)
    n = 1500
    assert result.t.shape == (n,) and result.true_state.shape == (n, 8) and result.counts.shape == (n, 4)
    assert result.estimated_state.shape == (n, 8) and result.codes.shape == (n, 2) and result.volts.shape == (n, 2)
    assert np.max(np.abs(result.true_state[:, 2:4])) < math.radians(12)  # it stayed up through both knocks
    # Each event acts at its own sample: identical runs up to it; the knock jumps the rates at once,
    # a force shows one sample later.
    no_knock = simulate(Lqr(params), quiet, 3.0)
    np.testing.assert_array_equal(result.true_state[:500], no_knock.true_state[:500])
    assert result.true_state[500, 6] > no_knock.true_state[500, 6]
    no_force = simulate(Lqr(params), unforced, 3.0)
    np.testing.assert_array_equal(no_knock.true_state[:1001], no_force.true_state[:1001])
    assert no_knock.true_state[1001, 5] > no_force.true_state[1001, 5]
    for k in (0, 777, n - 1):
        assert tuple(result.counts[k]) == si_to_counts(params, result.true_state[k, :4])
    np.testing.assert_allclose(result.volts, result.codes * 10.0 / 32767)
    np.testing.assert_allclose(result.info["angle_error"], result.estimated_state[:, 2])
    np.testing.assert_allclose(result.info["setpoint_x"], np.where(result.t >= 1.5, 0.02, 0.0))
    assert result.info["pair"].shape == (n, 2)


def test_simulate_applies_an_inclination_event_and_rejects_bad_controllers(params):
    scenario = Scenario(params=params, initial_state=tuple(on_stop(-STOP)), events=(Inclination(0.0, 0.1),))
    result = simulate(type("Idle", (), {"step": lambda self, t, s, sp: (0.0, 0.0)})(), scenario, 0.2)
    assert result.true_state[-1, 0] < 0  # slid downhill

    class Broken:
        def step(self, t, s, sp):
            return (math.nan, 0.0)

    with pytest.raises(ValueError, match="finite forces"):
        simulate(Broken(), scenario, 0.1)
    with pytest.raises(ValueError, match="strictly increasing"):
        Scenario(params=params, setpoints=((1.0, (0, 0)), (0.5, (0, 0))))
    with pytest.raises(ValueError, match="initial state"):
        Scenario(params=params, initial_state=(0.0,) * 3)
