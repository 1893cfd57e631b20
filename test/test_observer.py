"""Tests of the DTDO (paper Table 2) and its one-step reconstruction identity."""

import numpy as np
import pytest

from dtdo_attitude.params import scenario as sc
from dtdo_attitude.core.controller import DtdoController
from dtdo_attitude.sim import build
from dtdo_attitude.core.exceptions import ParameterError
from dtdo_attitude.core.model import QuadModel
from dtdo_attitude.core.observer import DisturbanceObserver
from dtdo_attitude.core.timeline import InputTimeline
from dtdo_attitude.sim.references import preview
from dtdo_attitude.core.types import AttitudeState


def test_first_estimate_is_zero_not_a_state_sized_spike():
    obs = DisturbanceObserver(QuadModel())
    d1, d2 = obs.update(0, (1.0, 2.0, 3.0), (0.5, 0.5, 0.5), InputTimeline())
    assert d1 == (0.0, 0.0, 0.0) and d2 == (0.0, 0.0, 0.0)


@pytest.mark.parametrize('rho,rho2', [(0.1, 0.1), (3.0, 0.01), (1e-4, 50.0)])
def test_rho_cancels_estimate_is_one_step_reconstruction(rho, rho2):
    m = QuadModel()
    obs, flown = DisturbanceObserver(m, rho, rho2), InputTimeline()
    x1, x2, u = (0.1, 0.2, -0.1), (0.3, -0.4, 0.2), (1.0, 2.0, -3.0)
    obs.update(0, x1, x2, flown)
    flown.apply(0, u)
    y1, y2 = (0.2, 0.1, 0.0), (0.1, 0.0, 0.3)
    d1, d2 = obs.update(10_000_000, y1, y2, flown)
    f = m.coupling(x2)
    for j in range(3):
        assert d1[j] == pytest.approx(y1[j] - x1[j] - 0.01 * x2[j], abs=1e-14)
        assert d2[j] == pytest.approx(y2[j] - x2[j] - 0.01 * f[j] - 0.01 * m.beta[j] * u[j],
                                      abs=1e-13)


@pytest.mark.slow
def test_on_the_paper_plant_d_hat_equals_previous_true_d_to_1e12():
    scen = sc.load('paper', {'duration': 30.0})
    plant = build.plant(scen)
    ctrl = DtdoController(scen.model, scen.gains)
    prev_d1 = prev_d2 = None
    worst = 0.0
    for k in range(int(round(scen.duration / 0.01))):
        ctrl.update(plant.state, preview(build.reference(scen.reference), k * 0.01, 0.01))
        d1_hat, d2_hat = ctrl.estimate
        if prev_d2 is not None:
            worst = max(worst, np.max(np.abs(np.subtract(d2_hat, prev_d2))),
                        np.max(np.abs(np.subtract(d1_hat, prev_d1))))
        plant.advance(ctrl.status.command)
        prev_d1, prev_d2 = plant.last_d1, plant.last_d2
    assert worst < 1e-12
    # The fault is in there: D2 reached T0*beta*mu ~ 0.33 rad/s per sample.
    assert abs(prev_d2[0, 0]) > 0.3


def test_a_measurement_not_newer_is_ignored_and_reset_forgets():
    obs, flown = DisturbanceObserver(QuadModel(), 0.3, 0.7), InputTimeline()
    obs.update(10, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0), flown)
    first = obs.update(20, (1.5, 2.0, 3.0), (4.0, 5.0, 6.5), flown)
    assert obs.update(20, (9.0, 9.0, 9.0), (9.0, 9.0, 9.0), flown) == first
    obs.reset()
    assert not obs.primed


def test_the_timeline_integrates_a_lagged_input_exactly_against_scipy():
    from scipy.integrate import solve_ivp
    tau = 0.04
    flown = InputTimeline(tau)
    switches = [(0, (1.0, -2.0, 0.5)), (7_300_000, (-3.0, 1.0, 2.0)),
                (19_100_000, (0.5, 0.5, 0.0))]
    for t, u in switches:
        flown.apply(t, u)

    def rhs(t, y):
        u = [c for s, c in switches if s * 1e-9 <= t][-1]
        x3, once = y[0:3], y[3:6]
        return np.concatenate([(np.array(u) - x3) / tau, x3, once])
    a, b = 2_000_000, 25_000_000
    y0 = np.concatenate([flown.lagged(a), np.zeros(6)])
    sol = solve_ivp(rhs, (a * 1e-9, b * 1e-9), y0, rtol=1e-11, atol=1e-14, max_step=1e-4)
    once, twice = flown.integrals(a, b)
    # to the solver's own accuracy (rtol 1e-11 across the input's switches: about 1e-9 rel)
    assert once == pytest.approx(tuple(sol.y[3:6, -1]), rel=1e-8, abs=1e-14)
    assert twice == pytest.approx(tuple(sol.y[6:9, -1]), rel=1e-8, abs=1e-16)
    assert flown.lagged(b) == pytest.approx(tuple(sol.y[0:3, -1]), abs=1e-9)


@pytest.mark.parametrize('rho,rho2,match', [(0.0, 0.1, 'rho: expected'), (0.1, -1.0, 'rho2'),
                                            (float('nan'), 0.1, 'rho')])
def test_non_positive_gains_rejected(rho, rho2, match):
    with pytest.raises(ParameterError, match=match):
        DisturbanceObserver(QuadModel(), rho, rho2)


def test_state_value_object_checks_finiteness():
    from dtdo_attitude.core.exceptions import StateError
    with pytest.raises(StateError, match='rates: expected 3 finite values'):
        AttitudeState.checked((0, 0, 0), (0, float('nan'), 0))
