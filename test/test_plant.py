"""Tests of the Euler and continuous plants."""

import math

import numpy as np
import pytest

from dtdo_attitude.disturbances import AdditiveFault, SinusoidalDisturbance
from dtdo_attitude.exceptions import ParameterError, StateError
from dtdo_attitude.model import QuadModel
from dtdo_attitude.plant import ContinuousPlant, EulerPlant
from dtdo_attitude.types import AttitudeState

M = QuadModel()


def test_euler_plant_is_the_paper_model_with_lumped_disturbances():
    dist = SinusoidalDisturbance()
    fault = AdditiveFault((5.0, 5.0, 5.0), 0.02, 1.0, period=0.01)
    plant = EulerPlant(M, dist, fault)
    plant.reset(AttitudeState((0.1, 0.2, 0.3), (0.01, -0.02, 0.03)))
    mu = np.zeros(3)
    for k in range(6):
        x1, x2 = plant.state.attitude, plant.state.rates
        t = k * 0.01
        d = 0.002 * math.sin(math.pi * t) + 0.002 * math.sin(10 * math.pi * t)
        u = (0.1 * k, -0.2, 0.05)
        big_d1 = (0.01 * d,) * 3
        big_d2 = tuple(0.01 * M.beta[j] * mu[j] + 0.01 * d for j in range(3))
        e1, e2 = M.euler_step(x1, x2, u, big_d1, big_d2)
        plant.advance(u)
        assert plant.state.attitude == pytest.approx(e1, abs=1e-15)
        assert plant.state.rates == pytest.approx(e2, abs=1e-14)
        # Paper recursion mu(k+1) = mu(k) + T0 (-mu(k) + dmu) once t_k >= onset.
        mu = mu + 0.01 * (-mu + 5.0) if t >= 0.02 - 1e-12 else mu
    assert plant.time == pytest.approx(0.06)


def test_euler_plant_refuses_sub_sample_steps():
    with pytest.raises(ParameterError, match='duration: the Euler plant steps exactly'):
        EulerPlant(M).advance((0, 0, 0), 0.005)


def test_continuous_plant_matches_closed_form_under_constant_torque():
    m = QuadModel(ixx=0.03, iyy=0.03, izz=0.03)  # alpha = 0
    plant = ContinuousPlant(m)
    u = (0.3, -0.6, 0.1)
    for _ in range(50):
        plant.advance(u)
    t = 0.5
    for j in range(3):
        acc = m.beta[j] * u[j]
        assert plant.state.rates[j] == pytest.approx(acc * t, rel=1e-12)
        assert plant.state.attitude[j] == pytest.approx(0.5 * acc * t * t, rel=1e-12)


def test_continuous_plant_rk4_converges_at_fourth_order_with_coupling():
    def final(step):
        plant = ContinuousPlant(QuadModel(ixx=0.02, iyy=0.03, izz=0.05), SinusoidalDisturbance(),
                                max_step=step)
        plant.reset(AttitudeState((0, 0, 0), (2.0, -1.5, 1.0)))
        for _ in range(100):
            plant.advance((0.5, -0.5, 0.2))
        return np.array(plant.state.attitude + plant.state.rates)

    ref = final(1e-4)
    e1, e2 = np.max(np.abs(final(2e-3) - ref)), np.max(np.abs(final(1e-3) - ref))
    assert e1 / e2 == pytest.approx(16.0, rel=0.2)
    assert e2 < 1e-9


def test_continuous_plant_reports_true_lumped_disturbance_in_control_units():
    fault = AdditiveFault((2.0, 0.0, 0.0), 0.0, 0.0)
    plant = ContinuousPlant(M, fault=fault)
    plant.advance((1.0, 0.0, 0.0))
    assert plant.last_disturbance == pytest.approx((2.0, 0.0, 0.0))


def test_plants_reject_non_finite_initial_state_and_commands():
    with pytest.raises(StateError, match='attitude'):
        ContinuousPlant(M).reset(AttitudeState((math.nan, 0, 0), (0, 0, 0)))
    with pytest.raises(StateError, match='command'):
        ContinuousPlant(M).advance((0.0, math.inf, 0.0))


def test_continuous_plant_splits_a_period_for_input_delay():
    a, b = ContinuousPlant(M), ContinuousPlant(M)
    a.advance((1.0, 0, 0), 0.003)
    a.advance((1.0, 0, 0), 0.007)
    b.advance((1.0, 0, 0), 0.01)
    assert a.state.attitude == pytest.approx(b.state.attitude, rel=1e-12)
