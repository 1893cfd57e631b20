"""
Tests of the Euler-solution check after a gap (live/branch.py).

The flights tick the node's own loop (:func:`~dtdo_attitude.bench.liveloop.fly`)
against the paper's continuous Euler-angle plant, errors from the plant's truth.
"""

import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from dtdo_attitude.bench.liveloop import fly
from dtdo_attitude.core.euler import body_to_euler_rates, euler_rates_to_body, \
    quaternion_from_euler
from dtdo_attitude.live import branch
from dtdo_attitude.live.branch import BranchCheck, other_solution
from dtdo_attitude.live.control_loop import LoopOptions
from dtdo_attitude.live.loop import Measurement, TickMonitor
from dtdo_attitude.params import scenario as sc
from dtdo_attitude.params.nodes import CONTROLLER_NODE_DEFAULTS
from dtdo_attitude.sim.sensor import TimingSpec

angle = st.floats(-3.0, 3.0)
rate = st.floats(-20.0, 20.0)


@given(st.tuples(angle, st.floats(-1.5, 1.5), angle), st.tuples(rate, rate, rate))
def test_the_other_solution_is_the_same_rotation_and_the_same_body_rates(attitude, rates):
    other, other_rates = other_solution(attitude, rates)
    q, q2 = quaternion_from_euler(*attitude), quaternion_from_euler(*other)
    assert abs(abs(float(np.dot(q, q2))) - 1.0) < 1e-9
    body = euler_rates_to_body(attitude, rates)
    np.testing.assert_allclose(euler_rates_to_body(other, other_rates), body, atol=1e-9)
    if abs(math.cos(attitude[1])) > 0.1:
        np.testing.assert_allclose(body_to_euler_rates(other, body), other_rates, atol=1e-7)


def _measurement(attitude, rates=(0.0, 0.0, 0.0), stamp_ns=0):
    return Measurement(stamp_ns, tuple(attitude), tuple(rates), (0.0, 0.0, 0.0, 1.0),
                       (0.0, 0.0, 0.0), stamp_ns, 1, 0.0)


@pytest.mark.parametrize('missed, armed', [(0.4, False), (0.6, True), (2.0, True)])
def test_a_check_runs_only_when_the_prediction_missed_the_chosen_solution(missed, armed):
    check = BranchCheck()
    assert check.arm(_measurement((0.1, 0.2, 0.3)), (0.1, 0.2 + missed, 0.3)) is armed
    assert check.active is armed and check.checks == int(armed)
    assert not check.arm(_measurement((0.1, 0.2, 0.3)), None)


def _paper(gap_start, gap):
    return sc.load('paper', {**CONTROLLER_NODE_DEFAULTS, 'plant': 'continuous',
                             'discretization': 'zoh', 'design.imu_rate': 1000.0,
                             'fault.onset_time': 3.0, 'duration': gap_start + gap + 2.5})


def _fly_gap(gap_start, gap, max_rate=1000.0):
    # The demo's controller (ros.demo.PAPER_CONTROLLER: recovery off, max_rate 1000), a 1 kHz
    # Imu, the paper's fault on from 3 s, the Imu silent for `gap` s from `gap_start`.
    return fly(_paper(gap_start, gap), TimingSpec(rate=1000.0),
               LoopOptions(recovery_enabled=False, max_rate=max_rate),
               gaps=[(gap_start, gap)], transport=0.0)


def test_after_a_long_gap_the_model_picks_the_solution_the_prediction_missed(monkeypatch):
    # After 2 s of zero torque under the fault the prediction misses by radians, and at this
    # phase the solution nearest it was the wrong one: on it the pitch command acts with the
    # wrong sign (the law doubled it every tick) and the vehicle was lost within 0.1 s.
    flight = _fly_gap(5.0, 2.0)
    assert not flight.diverged
    assert flight.loop.branch.checks == 1 and flight.loop.branch.switches == 1
    late = flight.error[flight.t > 8.0]
    assert np.max(np.abs(late)) < 1e-3
    _, _, values = flight.loop.diagnostics(None, TickMonitor(0.01))  # /diagnostics says so
    assert (values['euler_solution_checks'], values['euler_solution_switches']) == (1, 1)
    monkeypatch.setattr(branch, 'MISSED', math.inf)  # no check: the solution nearest stays
    assert _fly_gap(5.0, 2.0).diverged


@pytest.mark.parametrize('gap_start, gap', [(5.08, 2.0), (5.05, 1.0)])
def test_a_check_keeps_the_solution_the_model_fits(gap_start, gap):
    flight = _fly_gap(gap_start, gap)  # the prediction missed; its nearest was the right one
    assert flight.loop.branch.checks == 1 and flight.loop.branch.switches == 0
    late = flight.error[flight.t > gap_start + gap + 1.0]
    assert not flight.diverged and np.max(np.abs(late)) < 1e-3


def test_a_short_gap_leaves_the_solution_to_the_prediction():
    flight = _fly_gap(5.0, 0.2)
    assert flight.loop.branch.checks == 0 and not flight.diverged


def test_intervals_whose_rates_were_clipped_are_not_scored():
    # The phase the check saves at max_rate 1000; at 50 every rate after the gap is the limit,
    # no interval is scored, the solution nearest the prediction stays and the vehicle is lost.
    flight = _fly_gap(5.02, 2.0, max_rate=50.0)
    assert flight.loop.branch.checks == 1 and flight.loop.branch.switches == 0
    assert flight.loop.gate.clipped > 0 and flight.diverged
