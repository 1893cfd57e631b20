"""Tests of the Euler and continuous plants (one vehicle and n runs), and the delay line."""

import math

import numpy as np
import pytest

from dtdo_attitude.core.exceptions import ParameterError, StateError
from dtdo_attitude.core.model import QuadModel
from dtdo_attitude.core.types import AttitudeState
from dtdo_attitude.sim.disturbances import SinusoidalDisturbance
from dtdo_attitude.sim.faults import AdditiveFault
from dtdo_attitude.sim.plants import ContinuousPlant, EulerPlant, InputDelay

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


def test_continuous_plant_agrees_with_scipy_solve_ivp():
    from scipy.integrate import solve_ivp

    m = QuadModel(ixx=0.02, iyy=0.03, izz=0.05)
    u = np.array([0.5, -0.5, 0.2])
    plant = ContinuousPlant(m, SinusoidalDisturbance(amplitudes=(0.2, 0.1)), max_step=1e-3)
    plant.reset(AttitudeState((0, 0, 0), (2.0, -1.5, 1.0)))
    for _ in range(50):
        plant.advance(u)

    def rhs(t, x):
        d = 0.2 * math.sin(math.pi * t) + 0.1 * math.sin(10 * math.pi * t)
        f = m.coupling(x[3:])
        return [x[3] + d, x[4] + d, x[5] + d, *(f[j] + m.beta[j] * u[j] + d for j in range(3))]

    ref = solve_ivp(rhs, (0, 0.5), [0, 0, 0, 2.0, -1.5, 1.0], method='DOP853', rtol=1e-12,
                    atol=1e-12).y[:, -1]
    assert np.array(plant.state.attitude + plant.state.rates) == pytest.approx(ref, abs=1e-10)


def test_n_runs_equal_n_single_runs():
    scales = [1.0, 1.2, 0.8]
    batch = ContinuousPlant(M, SinusoidalDisturbance(), n=3, inertia_scale=scales)
    singles = [ContinuousPlant(M, SinusoidalDisturbance(), inertia_scale=s) for s in scales]
    u = np.array([[0.3, -0.2, 0.1], [0.1, 0.1, 0.1], [-0.2, 0.4, 0.0]])
    for _ in range(20):
        batch.advance(u)
        for i, p in enumerate(singles):
            p.advance(u[i])
    for i, p in enumerate(singles):
        assert batch.attitude[i] == pytest.approx(p.attitude[0], rel=1e-13, abs=1e-16)


def test_continuous_plant_reports_true_lumped_disturbance_in_control_units():
    fault = AdditiveFault((2.0, 0.0, 0.0), 0.0, 0.0)
    plant = ContinuousPlant(M, fault=fault)
    plant.advance((1.0, 0.0, 0.0))
    assert plant.last_disturbance[0] == pytest.approx((2.0, 0.0, 0.0))


def test_plants_reject_non_finite_initial_state_and_commands():
    with pytest.raises(StateError, match='attitude'):
        ContinuousPlant(M).reset(AttitudeState((math.nan, 0, 0), (0, 0, 0)))
    with pytest.raises(StateError, match='command'):
        ContinuousPlant(M).advance((0.0, math.inf, 0.0))
    with pytest.raises(ParameterError, match='inertia_scale'):
        ContinuousPlant(M, inertia_scale=-1.0)


def test_a_delayed_switch_inside_a_period_equals_two_held_segments():
    a, b = ContinuousPlant(M), ContinuousPlant(M)
    old, new = (1.0, 0.0, 0.0), (-0.5, 0.2, 0.0)
    a.advance(old, 0.0025)
    a.advance(new, 0.0075)
    b.advance(new, 0.01, previous=old, switch=0.0025)
    assert b.state.attitude == pytest.approx(a.state.attitude, rel=1e-12)
    assert b.state.rates == pytest.approx(a.state.rates, rel=1e-12)


def test_per_run_switch_times_match_one_run_each():
    switch = np.array([0.0, 0.0025, 0.006])
    batch = ContinuousPlant(M, n=3)
    old, new = np.array([[1.0, 0, 0]] * 3), np.array([[-0.5, 0.2, 0]] * 3)
    batch.advance(new, 0.01, previous=old, switch=switch)
    for i, s in enumerate(switch):
        one = ContinuousPlant(M)
        one.advance(new[i], 0.01, previous=old[i], switch=s)
        assert batch.attitude[i] == pytest.approx(one.attitude[0], rel=1e-13, abs=1e-18)


def test_input_delay_line_returns_the_commands_d_and_d_plus_one_samples_back():
    line = InputDelay([0.0, 1.5], n=2, period=0.01)
    assert line.switch == pytest.approx([0.0, 0.005])
    seen = []
    for k in range(1, 5):
        seen.append(line.push(np.full((2, 3), float(k))))
    prev, cur = seen[-1]
    assert cur[:, 0].tolist() == [4.0, 3.0] and prev[:, 0].tolist() == [3.0, 2.0]
    assert seen[0][1][1, 0] == 0.0  # before the start: zero input
    with pytest.raises(ParameterError, match='input_delay'):
        InputDelay(-0.1)
