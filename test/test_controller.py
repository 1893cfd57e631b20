"""Tests of the backstepping law (paper Table 3) and its options."""

import dataclasses
import math

import numpy as np
import pytest

from dtdo_attitude.params import scenario as sc
from dtdo_attitude.sim import build
from dtdo_attitude.core.controller import DtdoController, DtdoGains
from dtdo_attitude.core.exceptions import ParameterError, ParameterTypeError, StateError
from dtdo_attitude.core.model import QuadModel
from dtdo_attitude.sim.references import preview
from dtdo_attitude.core.types import AttitudeState, ReferencePreview

T0 = 0.01


def _run_paper(steps=3000, **overrides):
    scen = sc.load('paper', overrides)
    plant, ctrl = build.plant(scen), DtdoController(scen.model, scen.gains)
    log = []
    for k in range(steps):
        ref = preview(build.reference(scen.reference), k * T0, T0)
        ctrl.update(plant.state, ref)
        st = ctrl.status
        plant.advance(st.command)
        log.append((st, plant.last_d1, plant.last_d2, plant.state))
    return scen, log


@pytest.mark.slow
def test_paper_error_equations_hold_step_by_step():
    scen, log = _run_paper()
    a1, zeta = np.array(scen.gains.a1), np.array(scen.gains.zeta)
    worst1 = worst2 = 0.0
    for k in range(1, len(log) - 1):
        st, d1, d2, _ = log[k]
        nxt = log[k + 1][0]
        d1_tilde = np.subtract(d1, st.d1_hat)
        # e1(k+1) = T0 e2(k) - A1 e1(k) + D1_tilde(k)
        rhs1 = T0 * np.array(st.e2) - a1 * np.array(st.e1) + d1_tilde
        worst1 = max(worst1, np.max(np.abs(np.array(nxt.e1) - rhs1)))
        # e2(k+1) = -zeta e2(k) + D2_tilde(k) - chi_tilde(k), chi_tilde = v1(k+1) - chi(k)
        d2_tilde = np.subtract(d2, st.d2_hat)
        chi_tilde = np.array(nxt.v1) - np.array(st.chi)
        rhs2 = -zeta * np.array(st.e2) + d2_tilde - chi_tilde
        worst2 = max(worst2, np.max(np.abs(np.array(nxt.e2) - rhs2)))
    assert worst1 < 1e-12
    assert worst2 < 1e-9  # e2 is a rate: its terms are ~1/T0 larger


def test_without_disturbance_the_error_decays_with_poles_minus_a1_and_minus_zeta():
    m = QuadModel()
    ctrl = DtdoController(m, DtdoGains(a1=(0.5, 0.5, 0.5), zeta=(0.3, 0.3, 0.3)))
    x1, x2 = (0.1, 0.0, 0.0), (0.0, 0.0, 0.0)
    ref = ReferencePreview.hold((0.0, 0.0, 0.0))
    e1 = []
    for _ in range(40):
        u = ctrl.update(AttitudeState(x1, x2), ref)
        x1, x2 = m.euler_step(x1, x2, u)
        e1.append(ctrl.status.e1[0])
    # With e2 -> 0 after a few steps, e1(k+1) = -0.5 e1(k).
    assert e1[-1] / e1[-2] == pytest.approx(-0.5, rel=1e-6)


def test_saturation_clips_and_the_observer_sees_the_applied_command():
    m = QuadModel()
    ctrl = DtdoController(m, DtdoGains(command_limit=(0.5, 0.5, 0.5)))
    ref = ReferencePreview.hold((0.5, 0.0, 0.0))
    u = ctrl.update(AttitudeState(), ref)
    assert u[0] == 0.5 and ctrl.status.saturated[0]
    assert abs(ctrl.status.command_raw[0]) > 0.5
    x1, x2 = m.euler_step((0, 0, 0), (0, 0, 0), u)
    ctrl.update(AttitudeState(x1, x2), ref)
    # The plant did exactly what the applied command says: no disturbance estimated.
    assert ctrl.status.d2_hat == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)


def test_with_the_rotors_known_a_command_is_what_they_deliver_together():
    s = sc.load('airframe', {}, airframe='crazyflie')
    model = s.model
    assert model.rotors is not None        # the airframe file gives the rotor constants
    gains = dataclasses.replace(s.gains, use_observer=False)
    ref = ReferencePreview.hold((0.3, -0.3, 0.5))   # far off on every axis: each at its limit
    boxed = DtdoController(dataclasses.replace(model, rotors=None), gains)
    mixed = DtdoController(model, gains)
    per_axis = boxed.update(AttitudeState(), ref)
    u = mixed.update(AttitudeState(), ref)
    limit = gains.command_limit
    assert [abs(v) for v in per_axis] == pytest.approx(limit, rel=1e-12)
    # roll and pitch scaled down together, yaw cut first: PX4's order with air-mode off
    assert abs(u[0]) / limit[0] == pytest.approx(abs(u[1]) / limit[1], rel=1e-9)
    assert 0.5 <= abs(u[0]) / limit[0] < 0.6 and abs(u[2]) < 1e-9 * limit[2]
    assert all(mixed.status.saturated)
    # what is flown is deliverable: the rotors give it whole
    moment = model.torque(u)
    assert mixed._mixer.deliverable(moment, 0.0, 0.0) == pytest.approx(moment, rel=1e-9)
    # and it is what the controller predicts with: the timeline holds it, not the box
    assert mixed.timeline.last == pytest.approx(u, rel=1e-12)


def test_use_observer_false_ignores_estimates_but_still_reports_them():
    scen, log = _run_paper(1500, use_observer=False)
    st = log[-1][0]
    assert np.max(np.abs(st.d2_hat_command)) > 4.0  # the fault, seen but not used
    assert np.max(np.abs(st.tracking_error)) > 1e-3


def test_zoh_law_on_continuous_double_integrator_keeps_its_poles():
    from dtdo_attitude.sim.plants import ContinuousPlant
    m = QuadModel(ixx=0.03, iyy=0.03, izz=0.03)  # alpha = 0: a pure double integrator
    plant = ContinuousPlant(m, max_step=1e-4)
    plant.reset(AttitudeState((0.05, 0.0, 0.0), (0.0, 0.0, 0.0)))
    ctrl = DtdoController(m, DtdoGains(a1=(-0.6,) * 3, zeta=(-0.4,) * 3, discretization='zoh'))
    ref = ReferencePreview.hold((0.0, 0.0, 0.0))
    e1 = []
    for _ in range(40):
        plant.advance(ctrl.update(plant.state, ref))
        e1.append(ctrl.status.e1[0])
    assert e1[-1] / e1[-2] == pytest.approx(0.6, rel=1e-4)


def test_set_gains_keeps_the_observer_memory_and_the_commands_flown():
    ctrl = DtdoController(QuadModel(), DtdoGains())
    ctrl.update(AttitudeState(), ReferencePreview.hold((0.1, 0, 0)))
    memory, flown = ctrl.observer.last, len(ctrl.timeline)
    ctrl.set_gains(DtdoGains(a1=(0.1, 0.1, 0.1), rho=5.0))
    assert ctrl.observer.last == memory and len(ctrl.timeline) == flown
    assert ctrl.gains.a1 == (0.1, 0.1, 0.1)


@pytest.mark.parametrize('kwargs,error,match', [
    ({'a1': (0.2, 1.0, 0.2)}, ParameterError, r'a1: expected 3 values in \(-1, 1\), got '
                                              r'\[0.2, 1.0, 0.2\]'),
    ({'zeta': (-1.5, 0.2, 0.2)}, ParameterError, r'zeta: expected 3 values in \(-1, 1\)'),
    ({'zeta': (0.2, 0.2)}, ParameterTypeError, 'zeta: expected 3 values, got 2'),
    ({'a1': 'fast'}, ParameterTypeError, "a1: expected a float, got 'fast'"),
    ({'a1': (math.nan, 0, 0)}, ParameterError, 'a1'),
    ({'discretization': 'tustin'}, ParameterError, 'discretization: expected one of euler, zoh'),
    ({'command_limit': (-1, 0, 0)}, ParameterError, 'command_limit'),
    ({'rho': 0.0}, ParameterError, r'rho: expected a value in \[1e-09, 1e\+09\], got 0.0'),
    ({'lag_compensation': 0.0}, ParameterError, r'lag_compensation: expected a value in '
                                                r'\[0.001, 1\]'),
    ({'angle_gain': 0.0, 'observer_bandwidth': 4.0}, ParameterError,
     r'estimator.angle_gain: expected a value in \[0.001, 1\], got 0.0'),
    ({'rate_gain': 1.5, 'observer_bandwidth': 4.0}, ParameterError,
     r'estimator.rate_gain: expected a value in \[0.001, 1\], got 1.5'),
    ({'rate_gain': math.nan, 'observer_bandwidth': 4.0}, ParameterError,
     'estimator.rate_gain: expected a finite number'),
    ({'angle_gain': 0.5}, ParameterError, r'below 1 \(0.5, 1\) need observer.bandwidth > 0'),
])
def test_bad_gains_are_rejected_with_the_value_named(kwargs, error, match):
    with pytest.raises(error, match=match):
        DtdoGains(**kwargs)


@pytest.mark.parametrize('state', [
    AttitudeState((math.nan, 0.0, 0.0), (0.0, 0.0, 0.0)),
    AttitudeState((0.0, 0.0, 0.0), (0.0, math.inf, 0.0)),
])
def test_non_finite_state_is_rejected_before_the_law(state):
    ctrl = DtdoController()
    with pytest.raises(StateError, match='expected finite state'):
        ctrl.update(state, ReferencePreview.hold((0.0, 0.0, 0.0)))
    assert not ctrl.observer.primed  # nothing reached the observer


def test_wrong_reference_shape_rejected():
    with pytest.raises(StateError, match='expected 3 samples'):
        ReferencePreview.checked(((0, 0, 0), (0, 0, 0)))


def _double_integrator_run(times_ms, d1, d2, discretization='zoh', tau=0.0):
    """
    Fly a double integrator (alpha = 0) with constant disturbances d1 (rad/s), d2 (rad/s^2).

    Ticks every 10 ms; the controller measures at ``times_ms`` (any instants, several or
    none per tick) and commands on the ticks. The plant is integrated exactly (sympy-free:
    the double integral of a piecewise-constant, lagged input, as the timeline does, but
    here in 0.1 ms Euler-Cromer-free closed form per sub-step). Returns the estimates.
    """
    model = QuadModel(ixx=0.03, iyy=0.03, izz=0.03, motor_time_constant=tau)
    ctrl = DtdoController(model, DtdoGains(a1=(-0.6,) * 3, zeta=(-0.6,) * 3,
                                           discretization=discretization))
    x1, x2, x3 = np.zeros(3), np.zeros(3), np.zeros(3)
    beta = np.array(model.beta)
    t, u, events = 0.0, np.zeros(3), sorted({*(float(v) for v in times_ms)})
    hold = ReferencePreview.hold((0.05, -0.03, 0.02))
    h = 1e-5
    for k in range(int(max(events) // 10) + 2):
        for ms in [e for e in events if k * 10 <= e < (k + 1) * 10] + [None]:
            target = (k + 1) * 0.01 if ms is None else ms * 1e-3
            while t < target - 1e-12:  # exact for constant acceleration, the lag stepped exactly
                dt = min(h, target - t)
                a = np.exp(-dt / tau) if tau else 0.0
                x3_next = u + (x3 - u) * a
                once = u * dt + (x3 - u) * tau * (1 - a) if tau else u * dt
                twice = (u * dt * dt / 2 + (x3 - u) * tau * (dt - tau * (1 - a))) if tau \
                    else u * dt * dt / 2
                x1 = x1 + dt * x2 + beta * twice + dt * d1 + 0.5 * dt * dt * d2
                x2 = x2 + beta * once + dt * d2
                x3, t = x3_next, t + dt
            if ms is not None:
                ctrl.measure(int(round(ms * 1e6)), tuple(x1), tuple(x2))
        if ctrl.observer.primed:
            u = np.array(ctrl.command(int(round((k + 1) * 1e7)), hold))
    return ctrl.estimate


@pytest.mark.slow
@pytest.mark.parametrize('tau', [0.0, 0.05])
def test_measurements_at_any_instants_estimate_a_constant_disturbance_exactly(tau):
    # Timing is never read as a disturbance: measured on the tick grid, off it, twice a
    # tick or once every three ticks, the zoh estimate of constant d1, d2 is exact per T0.
    d1, d2 = np.array([1e-3, -2e-3, 5e-4]), np.array([0.4, -0.2, 0.3])
    rng = np.random.default_rng(3)
    grids = {'ticks': np.arange(0, 300, 10.0), 'offset': np.arange(0, 300, 10.0) + 3.7,
             'jittered 1 kHz': np.sort(rng.uniform(0, 300, 300)),
             'every 30 ms': np.arange(2.5, 300, 30.0)}
    for name, times in grids.items():
        e1, e2 = _double_integrator_run(times, d1, d2, tau=tau)
        assert np.allclose(e1, T0 * d1, atol=1e-9), name
        assert np.allclose(e2, T0 * d2, atol=1e-9), name


def test_a_tick_without_a_measurement_flies_the_prediction_and_keeps_the_estimate():
    # X(k+1) = M(X(k), U(k)) + D with D constant (the paper's Euler model): after the
    # observer has D, ticks with no new sample fly the state predicted from the model and
    # D_hat, and the next measurement, two periods later, is estimated exactly again. (With
    # alpha = 0: over two periods the observer evaluates F at the rate it predicts, not the
    # one the disturbance made, which is exact only without coupling.)
    model = QuadModel(ixx=0.03, iyy=0.03, izz=0.03)
    d1, d2 = (1e-3, -2e-3, 5e-4), (0.02, -0.01, 0.03)
    ctrl = DtdoController(model, DtdoGains(discretization='euler'))
    x1, x2 = (0.05, -0.02, 0.1), (0.3, -0.2, 0.4)

    def step(x1, x2, u):
        f = model.coupling(x2)
        return (tuple(x1[j] + T0 * x2[j] + d1[j] for j in range(3)),
                tuple(x2[j] + T0 * f[j] + T0 * model.beta[j] * u[j] + d2[j] for j in range(3)))
    hold = ReferencePreview.hold((0.0, 0.0, 0.0))
    for k in range(3):
        u = ctrl.update(AttitudeState(x1, x2), hold)
        x1, x2 = step(x1, x2, u)
    predicted = ctrl.predict(3 * ctrl.period_ns)
    assert predicted[0] == pytest.approx(x1, abs=1e-12)
    assert predicted[1] == pytest.approx(x2, abs=1e-9)
    u = ctrl.command(3 * ctrl.period_ns, hold)  # no measurement: the law on the prediction
    x1, x2 = step(x1, x2, u)
    ctrl.update(AttitudeState(x1, x2), hold, t_ns=4 * ctrl.period_ns)
    assert ctrl.estimate[0] == pytest.approx(d1, abs=1e-12)
    assert ctrl.estimate[1] == pytest.approx(d2, abs=1e-9)


def test_a_command_before_any_measurement_is_refused_with_the_reason():
    with pytest.raises(StateError, match='no measurement yet'):
        DtdoController().command(0, ReferencePreview.hold((0.0, 0.0, 0.0)))


@pytest.mark.parametrize('blend', [(1.0, 1.0), (0.4, 0.6)])
def test_the_batch_of_runs_is_the_same_law_as_one_vehicle(blend):
    m = QuadModel(motor_time_constant=0.03)
    gains = DtdoGains(a1=(-0.8,) * 3, zeta=(-0.6,) * 3, discretization='zoh',
                      lag_compensation=0.7, observer_bandwidth=5.0, command_limit=(8.0,) * 3,
                      angle_gain=blend[0], rate_gain=blend[1])
    one = DtdoController(m, gains)
    many = DtdoController.for_runs(m, gains, 4, a1=-0.8, zeta=-0.6, observer_bandwidth=5.0)
    rng = np.random.default_rng(1)
    for k in range(50):
        x1, x2 = rng.normal(0, 0.1, 3), rng.normal(0, 1.0, 3)
        ref = ReferencePreview(tuple(tuple(v) for v in rng.normal(0, 0.1, (3, 3))))
        a = one.update(AttitudeState(tuple(x1), tuple(x2)), ref)
        many.measure(k * one.period_ns, np.tile(x1, (4, 1)), np.tile(x2, (4, 1)))
        b = many.command(k * one.period_ns, ReferencePreview(np.array(ref.angles)[:, None, :],
                                                             np.zeros((3, 1, 3))))
        assert np.allclose(b, np.tile(a, (4, 1)), rtol=1e-12, atol=1e-12)


def _ramp_run(order, bandwidth=4.0, slope=2.0, periods=300):
    """Hold zero on a double integrator while an additive fault ramps at ``slope`` units/s."""
    from dtdo_attitude.sim.plants import ContinuousPlant
    m = QuadModel(ixx=0.03, iyy=0.03, izz=0.03)
    plant = ContinuousPlant(m, max_step=1e-3)
    plant.reset(AttitudeState())
    ctrl = DtdoController(m, DtdoGains(a1=(-0.7,) * 3, zeta=(-0.7,) * 3, discretization='zoh',
                                       observer_bandwidth=bandwidth, observer_order=order))
    hold = ReferencePreview.hold((0.0, 0.0, 0.0))
    trail, error = [], []
    for k in range(periods):
        fault = slope * k * m.sample_period  # control units, held over the period
        u = ctrl.update(plant.state, hold)
        plant.advance(tuple(v + fault for v in u))
        if k >= periods - 100:  # the ramp's steady state
            trail.append(fault - ctrl.status.d2_hat_command[0])
            error.append(abs(plant.state.attitude[0]))
    return float(np.mean(trail)), max(error), ctrl


def test_a_type_2_q_filter_follows_a_ramping_fault_without_the_low_pass_lag():
    slope, t0 = 2.0, 0.01
    q = math.exp(-2.0 * math.pi * 4.0 * t0)
    lag1, err1, _ = _ramp_run(1, slope=slope)
    lag2, err2, ctrl = _ramp_run(2, slope=slope)
    # The exact estimate is one period old; the low-pass adds q / (1 - q) periods of the
    # ramp (3.5 at 4 Hz), the type-2 filter none: 2 L - L^2 has a double zero at z = 1.
    assert lag1 == pytest.approx(slope * t0 * (1.0 + q / (1.0 - q)), rel=1e-3)
    assert lag2 == pytest.approx(slope * t0, rel=1e-3)
    assert err2 < 0.25 * err1  # 1.5e-4 against 6.7e-4 rad measured
    assert len(ctrl._filtered) == 4  # both low-passes of both estimates


def test_the_q_filter_order_can_change_on_the_fly_without_a_jump():
    _, _, ctrl = _ramp_run(1, periods=50)
    before = ctrl.estimate
    ctrl.set_gains(dataclasses.replace(ctrl.gains, observer_order=2))
    ctrl.measure(ctrl.observer.last[0], ctrl.observer.last[1], ctrl.observer.last[2])
    # the second low-pass starts where the first is: the same sample gives the same estimate
    assert np.allclose(ctrl.estimate, before, rtol=0.0, atol=1e-12)


@pytest.mark.parametrize('order', [0, 3, 1.5])
def test_a_q_filter_order_other_than_1_or_2_is_refused(order):
    with pytest.raises((ParameterError, ParameterTypeError), match='observer.order'):
        DtdoGains(observer_order=order)


def _noisy_paper(gain, bandwidth=8.0, seed=0):
    """Fly the paper scenario at 1 mrad / 10 mrad/s noise; return the truth RMS after the fault."""
    from dtdo_attitude.sim.simulate import simulate

    r = simulate(sc.load('paper', {'noise.angle_std': 1e-3, 'noise.rate_std': 1e-2,
                                   'seed': seed, 'observer.bandwidth': bandwidth,
                                   'estimator.angle_gain': gain, 'estimator.rate_gain': gain}))
    return float(np.max(r.metrics().rms_error_post_fault))


@pytest.mark.slow
def test_a_blend_of_the_measurement_and_the_prediction_lowers_what_noise_costs():
    # The paper's gains fly the noise they measure: 2.3e-3 rad RMS at 1 mrad noise with an
    # 8 Hz Q-filter; taking 30% of each measurement, 8.9e-4 (measured, two seeds).
    for seed in (0, 1):
        whole, blended = _noisy_paper(1.0, seed=seed), _noisy_paper(0.3, seed=seed)
        assert blended < 0.5 * whole, (seed, whole, blended)


def test_a_blend_still_leaves_no_error_under_a_constant_fault():
    """The estimate stays unbiased: a constant additive fault is held to zero error."""
    from dtdo_attitude.sim.plants import ContinuousPlant
    m = QuadModel(ixx=0.03, iyy=0.03, izz=0.03)  # instant actuators, as the plant's
    plant = ContinuousPlant(m, max_step=1e-3)
    plant.reset(AttitudeState())
    ctrl = DtdoController(m, DtdoGains(a1=(-0.7,) * 3, zeta=(-0.7,) * 3, discretization='zoh',
                                       observer_bandwidth=4.0, angle_gain=0.2, rate_gain=0.3))
    hold, fault = ReferencePreview.hold((0.0, 0.0, 0.0)), (2.0, -1.0, 0.5)  # control units
    for _ in range(1500):
        u = ctrl.update(plant.state, hold)
        plant.advance(tuple(a + b for a, b in zip(u, fault)))
    assert np.max(np.abs(plant.state.attitude)) < 1e-7
    assert ctrl.status.d2_hat_command == pytest.approx(fault, rel=1e-5)
