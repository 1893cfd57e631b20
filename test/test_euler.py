"""Tests of the ZYX quaternion conversion and the continuous Euler extraction."""

import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from dtdo_attitude.core.euler import euler_nearest, quaternion_from_euler, wrapped


def _sweep(path):
    prev = path[0]
    worst = 0.0
    for true in path:
        got = euler_nearest(quaternion_from_euler(*true), prev)
        worst = max(worst, max(abs(a - b) for a, b in zip(got, true)))
        prev = got
    return worst


def test_pitch_sweep_through_plus_and_minus_half_pi_is_continuous():
    th = np.linspace(-3.5, 3.5, 7001)
    path = [(0.3 + 0.1 * t, t, -0.2 + 0.05 * t) for t in th]
    assert _sweep(path) < 1e-6


def test_yaw_sweep_through_plus_minus_pi_is_continuous():
    ps = np.linspace(-7.0, 7.0, 7001)
    assert _sweep([(0.1, -0.2, p) for p in ps]) < 1e-9


def test_paper_profile_reaches_two_radians_of_pitch():
    t = np.arange(0, 30, 0.01)
    path = [(1.5 * math.erf(0.3 * x), 2.0 * math.erf(0.3 * x), 0.0) for x in t]
    assert _sweep(path) < 1e-6


@pytest.mark.parametrize('pitch', [math.pi / 2, -math.pi / 2])
def test_exactly_at_the_singularity_the_prediction_split_is_kept(pitch):
    true = (0.4, pitch, -0.3)
    got = euler_nearest(quaternion_from_euler(*true), true)
    assert got == pytest.approx(true, abs=1e-6)


@given(st.floats(-3, 3), st.floats(-1.5, 1.5), st.floats(-3, 3))
def test_round_trip_in_the_principal_range(r, p, y):
    got = euler_nearest(quaternion_from_euler(r, p, y), (r, p, y))
    assert got == pytest.approx((r, p, y), abs=1e-6)


def test_quaternion_is_unit_and_zyx():
    q = quaternion_from_euler(0.0, 0.0, math.pi / 2)
    assert q == pytest.approx((0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)))
    assert sum(v * v for v in quaternion_from_euler(0.3, 1.2, -2.0)) == pytest.approx(1.0)


@given(st.floats(-50.0, 50.0), st.integers(-5, 5))
def test_a_wrapped_difference_is_the_same_for_every_whole_turn_and_within_half_a_turn(e, turns):
    w = wrapped(np.array([e, e + 2.0 * math.pi * turns]))
    assert abs(w[0]) <= math.pi + 1e-12
    assert w[1] == pytest.approx(w[0], abs=1e-9) or abs(abs(w[0]) - math.pi) < 1e-9
    assert math.cos(w[0]) == pytest.approx(math.cos(e), abs=1e-9)
    assert math.sin(w[0]) == pytest.approx(math.sin(e), abs=1e-9)
