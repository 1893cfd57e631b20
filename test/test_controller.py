"""Tests of the backstepping law (paper Table 3) and its options."""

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


def test_set_gains_keeps_observer_memory():
    ctrl = DtdoController(QuadModel(), DtdoGains())
    ctrl.update(AttitudeState(), ReferencePreview.hold((0.1, 0, 0)))
    mem = ctrl.observer.memory
    ctrl.set_gains(DtdoGains(a1=(0.1, 0.1, 0.1), rho=5.0))
    assert ctrl.observer.memory[0] == pytest.approx(mem[0])
    assert ctrl.gains.a1 == (0.1, 0.1, 0.1)


@pytest.mark.parametrize('kwargs,error,match', [
    ({'a1': (0.2, 1.0, 0.2)}, ParameterError, r'a1: expected 3 values in \(-1, 1\), got '
                                              r'\[0.2, 1.0, 0.2\]'),
    ({'zeta': (-1.5, 0.2, 0.2)}, ParameterError, r'zeta: expected 3 values in \(-1, 1\)'),
    ({'zeta': (0.2, 0.2)}, ParameterTypeError, 'zeta: expected 3 values, got 2'),
    ({'a1': 'fast'}, ParameterTypeError, "a1: expected 3 numbers, got 'fast'"),
    ({'a1': (math.nan, 0, 0)}, ParameterError, 'a1'),
    ({'discretization': 'tustin'}, ParameterError, 'discretization: expected one of euler, zoh'),
    ({'command_limit': (-1, 0, 0)}, ParameterError, 'command_limit'),
    ({'rho': 0.0}, ParameterError, 'rho: expected a finite positive'),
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


def _paper_with_holds(holds, on_hold, steps=600):
    """Fly the paper's loop with its fault at 2 s; ticks in ``holds`` find no new sample."""
    scen = sc.load('paper', {'fault.onset_time': 2.0})
    plant, ctrl = build.plant(scen), DtdoController(scen.model, scen.gains)
    reference, u, worst = build.reference(scen.reference), (0.0, 0.0, 0.0), 0.0
    for k in range(steps):
        ref = preview(reference, k * T0, T0)
        if k in holds:  # the plant flies the last command again
            on_hold(ctrl, u)
        else:
            if k - 1 in holds and on_hold is _reset:
                ctrl.reset()
            u = ctrl.update(plant.state, ref)
        plant.advance(u)
        if k >= 150:
            worst = max(worst, float(np.max(np.abs(np.subtract(plant.state.attitude,
                                                               preview(reference, (k + 1) * T0,
                                                                       T0).angles[0])))))
    return worst


def _reset(ctrl, u):
    pass  # the return resets the observer (what the node did before coast)


def test_a_held_tick_that_coasts_keeps_the_faults_estimate_and_a_reset_loses_it():
    clean = _paper_with_holds(set(), None)
    coasted = _paper_with_holds({300}, DtdoController.coast)  # 1 s into the fault's rise
    reset = _paper_with_holds({300}, _reset)
    assert clean < 2e-4
    assert coasted == pytest.approx(clean, rel=0.05)
    assert reset > 20 * clean  # 8.0e-3 rad: a period flown without the fault's estimate
    two = _paper_with_holds({230, 231}, DtdoController.coast)
    assert two < 0.5 * _paper_with_holds({230, 231}, _reset)


def test_coast_predicts_a_constant_disturbance_exactly_on_the_observers_own_model():
    # X(k+1) = M(X(k), U(k)) + D with D constant: after the observer has it, a period without a
    # sample predicted from M and D_hat leaves the next estimate exact (1e-12).
    model, d1, d2 = QuadModel(), (1e-3, -2e-3, 5e-4), (0.02, -0.01, 0.03)
    ctrl = DtdoController(model, DtdoGains(discretization='euler'))
    x1, x2 = (0.05, -0.02, 0.1), (0.3, -0.2, 0.4)

    def step(x1, x2, u):
        f = model.coupling(x2)
        return (tuple(x1[j] + T0 * x2[j] + d1[j] for j in range(3)),
                tuple(x2[j] + T0 * f[j] + T0 * model.beta[j] * u[j] + d2[j] for j in range(3)))
    hold = ReferencePreview.hold((0.0, 0.0, 0.0))
    for _ in range(3):
        u = ctrl.update(AttitudeState(x1, x2), hold)
        x1, x2 = step(x1, x2, u)
    for _ in range(2):  # two held periods
        ctrl.coast(u)
        x1, x2 = step(x1, x2, u)
    ctrl.update(AttitudeState(x1, x2), hold)
    st = ctrl.observer.status
    assert st.d1_hat == pytest.approx(d1, abs=1e-12) and st.d2_hat == pytest.approx(d2, abs=1e-12)


def test_coast_before_the_first_sample_does_nothing_and_a_bad_command_is_named():
    ctrl = DtdoController()
    ctrl.coast((1.0, 2.0, 3.0))
    assert not ctrl.observer.primed
    ctrl.update(AttitudeState(), ReferencePreview.hold((0.0, 0.0, 0.0)))
    with pytest.raises(StateError, match=r'coast: expected 3 finite command values, got \[nan'):
        ctrl.coast((math.nan, 0.0, 0.0))
