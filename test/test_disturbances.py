"""Tests of the external disturbances (paper sines, torque step), broadcast over runs."""

import numpy as np
import pytest

from dtdo_attitude.core.exceptions import StateError
from dtdo_attitude.sim.disturbances import (DisturbanceSum, SinusoidalDisturbance,
                                            StepTorqueDisturbance)


def full(value, t):
    """Broadcast a disturbance to its documented shape t.shape + (3,)."""
    return np.broadcast_to(value, np.shape(t) + (3,))


def test_paper_disturbance_values():
    d = SinusoidalDisturbance()
    t = np.array([0.05, 0.3])
    expect = 0.002 * np.sin(np.pi * t) + 0.002 * np.sin(10 * np.pi * t)
    assert full(d.d1(t), t)[:, 1] == pytest.approx(expect, abs=1e-18)
    assert full(d.d2(t), t)[:, 2] == pytest.approx(expect, abs=1e-18)
    assert not np.any(SinusoidalDisturbance(d2_enabled=False).d2(t))
    d1, d2 = SinusoidalDisturbance(d1_enabled=False).both(t)
    assert not np.any(d1) and full(d2, t)[:, 0] == pytest.approx(expect, abs=1e-18)


def test_per_run_amplitudes_broadcast_over_stage_times():
    d = SinusoidalDisturbance(amplitudes=[[0.002, 0.002], [0.0, 0.0], [0.004, 0.0]])
    t = np.full((5, 3), 0.05)                       # 5 stage times, 3 runs
    v = full(d.d2(t), t)
    assert v.shape == (5, 3, 3)
    s1, s10 = np.sin(0.05 * np.pi), np.sin(0.5 * np.pi)
    assert v[2, :, 0] == pytest.approx([0.002 * (s1 + s10), 0.0, 0.004 * s1], abs=1e-18)


def test_torque_step_acts_through_the_true_inertia_from_its_onset():
    beta = np.array([[10.0, 10.0, 25.0], [5.0, 5.0, 12.5]])   # two runs, the second 2x inertia
    d = StepTorqueDisturbance([[1.0, 0.0, 2.0]] * 2, beta, onset=[1.0, 2.0])
    t = np.array([[0.5, 1.5], [1.5, 2.5]])
    v = full(d.d2(t), t)
    assert v[0, 0] == pytest.approx([0, 0, 0]) and v[1, 0] == pytest.approx([10, 0, 50])
    assert v[0, 1] == pytest.approx([0, 0, 0]) and v[1, 1] == pytest.approx([5, 0, 25])
    assert not np.any(d.d1(np.array([3.0])))


def test_sum_adds_both_channels():
    s = DisturbanceSum((SinusoidalDisturbance(), StepTorqueDisturbance((1, 1, 1), (2, 2, 2))))
    t = np.array([0.05])
    d1, d2 = s.both(t)
    assert full(d1, t) == pytest.approx(full(SinusoidalDisturbance().d1(t), t))
    assert full(d2, t) == pytest.approx(full(SinusoidalDisturbance().d2(t), t) + 2.0)


def test_bad_amplitudes_are_named():
    with pytest.raises(StateError, match='disturbance.amplitudes'):
        SinusoidalDisturbance(amplitudes=(np.nan, 0.0))
