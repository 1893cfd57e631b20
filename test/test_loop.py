"""Tests of the ROS-free live-loop pieces (gates, reference preview, supervisor, checks)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dtdo_attitude.core.euler import body_to_euler_rates, quaternion_from_euler
from dtdo_attitude.params.table import CONTROLLER_PARAMETERS
from dtdo_attitude.sim.references import ErfReference
from dtdo_attitude.live.loop import (ImuGate, ReferenceBuffer, TickMonitor, check_change,
                                     command_segments)


def test_reference_buffer_previews_the_paper_profile_to_micro_radians():
    ref, buf = ErfReference(), ReferenceBuffer()
    epoch = 1_797_000_000 * 10 ** 9  # stamps since the epoch, as ROS has them
    for k in range(300):
        buf.add(epoch + k * 10_000_000, ref.sample(k * 0.01)[0])
    t = 2.995  # between the last sample and the next: extrapolate 5, 15, 25 ms
    p = buf.preview(epoch + 2_995_000_000, 0.01)
    for i in range(3):
        a, r = ref.sample(t + 0.01 * i)
        assert p.angles[i] == pytest.approx(a, abs=2e-6)
        assert p.rates[i] == pytest.approx(r, abs=2e-4)


def test_an_aged_reference_previews_every_point_on_the_profile():
    # A reference that arrived 9 ms late, previewed 3 ms ahead (the modelled input delay):
    # t + 2 T0 lies 32 ms past the newest sample, beyond a 3-period horizon on the first
    # point, and must not be bent onto it (that kink cost the demo 8 mrad of tracking).
    ref, buf = ErfReference(), ReferenceBuffer(horizon=3)
    epoch = 1_797_000_000 * 10 ** 9
    for k in range(100):
        buf.add(epoch + k * 10_000_000 + 5_000_000, ref.sample(k * 0.01 + 0.005)[0])
    t = 0.995 + 0.009 + 0.003
    p = buf.preview(epoch + int(round(t * 1e9)), 0.01)
    for i in range(3):
        a, r = ref.sample(t + 0.01 * i)
        assert p.angles[i] == pytest.approx(a, abs=5e-6)
        assert p.rates[i] == pytest.approx(r, abs=5e-4)


def test_the_preview_reaches_past_the_input_delay_on_top_of_its_horizon():
    # PX4 through uXRCE-DDS: a 30 ms modelled delay at a 250 Hz tick, the reference at
    # 100 Hz stamped when published. The law's reference is the one at tick + 30 ms; a
    # 3-period horizon alone (12 ms) handed it the reference 18-28 ms late.
    ref, epoch = ErfReference(), 1_797_000_000 * 10 ** 9
    bufs = [ReferenceBuffer(horizon=3) for _ in range(2)]
    for k in range(60):
        for buf in bufs:
            buf.add(epoch + k * 10_000_000, ref.sample(k * 0.01)[0])
    t = 0.59 + 0.008 + 0.03  # the newest sample 8 ms old at the tick, then the delay
    at = epoch + int(round(t * 1e9))
    ahead, clipped = bufs[0].preview(at, 0.004, 0.03), bufs[1].preview(at, 0.004)
    for i in range(3):
        assert ahead.angles[i] == pytest.approx(ref.sample(t + 0.004 * i)[0], abs=2e-5)
    late = ref.sample(0.59 + 0.012)[0]  # where the horizon alone stops
    assert clipped.angles[0] == pytest.approx(late, abs=2e-5)
    assert abs(ahead.angles[0][0] - clipped.angles[0][0]) > 1e-3  # 26 ms of the erf's climb


def test_a_step_in_the_reference_starts_the_fit_afresh_and_a_smooth_profile_never_does():
    # A quadratic through (0, 0, 0.2) extrapolated 32 ms reads 2.4 rad; the law asked for
    # 125 N m. From the step on, the preview holds the new value, then fits anew.
    buf = ReferenceBuffer()
    for k in range(10):
        buf.add(k * 10 ** 7, (0.0, 0.0, 0.0))
    buf.add(10 ** 8, (0.2, -0.1, 0.0))
    p = buf.preview(10 ** 8 + 12 * 10 ** 6, 0.01)
    assert buf.discontinuities == 1
    assert p.angles == ((0.2, -0.1, 0.0),) * 3 and p.rates == ((0.0, 0.0, 0.0),) * 3
    ref, smooth = ErfReference(), ReferenceBuffer()
    for k in range(1000):
        smooth.add(k * 10 ** 7, ref.sample(k * 0.01)[0])
    assert smooth.discontinuities == 0


def test_reference_buffer_rejects_bad_samples_and_restarts_on_time_reversal():
    buf = ReferenceBuffer()
    assert not buf.add(0.0, (math.nan, 0, 0))
    assert not buf.add(0.0, (20.0, 0, 0))
    assert buf.dropped == {'non_finite': 1, 'angle_out_of_range': 1}
    assert buf.preview(0, 0.01) is None
    buf.add(10 ** 9, (0.1, 0, 0))
    buf.add(2 * 10 ** 9, (0.2, 0, 0))
    buf.add(5 * 10 ** 8, (0.3, 0, 0))  # the publisher restarted
    assert len(buf.samples) == 1 and buf.preview(6 * 10 ** 8, 0.01).angles[0] == (0.3, 0, 0)


def _accept(gate, q, rates, stamp, now=None):
    good = gate.check(q, rates, stamp, now)
    return None if good is None else gate.measure([good])


def test_imu_gate_normalizes_and_counts():
    gate = ImuGate(max_rate=10.0)
    q = tuple(1.01 * v for v in quaternion_from_euler(0.1, 0.2, 0.3))
    s = _accept(gate, q, (0.0, 0.0, 0.0), 0)
    assert s.attitude == pytest.approx((0.1, 0.2, 0.3))
    assert _accept(gate, (0, 0, 0, 0), (0, 0, 0), 1_000_000) is None
    assert _accept(gate, q, (101.0, 0, 0), 2_000_000) is None         # 10x max_rate: broken
    assert gate.dropped == {'bad_quaternion_norm': 1, 'rate_implausible': 1}
    s = _accept(gate, q, (11.0, 0, 0), 3_000_000)                      # fast: clipped, kept
    assert s is not None and gate.clipped == 1
    assert s.rates == pytest.approx(body_to_euler_rates(s.attitude, (10.0, 0, 0)))
    assert _accept(gate, q, (0, 0, 0), 3_000_000) is None              # same stamp again
    assert _accept(gate, q, (0, 0, 0), 2_500_000) is None              # out of order
    assert gate.dropped['stamp_duplicate'] == 1 and gate.dropped['stamp_out_of_order'] == 1
    assert gate.refusals() == {'stamp_duplicate': 1, 'stamp_out_of_order': 1}


def test_a_window_of_samples_is_measured_as_their_mean_at_their_mean_stamp():
    gate = ImuGate()
    rates = (0.5, -0.2, 0.1)
    samples = []
    for k in range(10):  # a vehicle turning at constant rates, sampled at 1 kHz
        t = k * 1e-3
        att = tuple(0.1 + r * t for r in rates)
        q = quaternion_from_euler(*att)
        if k % 2:
            q = tuple(-v for v in q)  # the same rotations, the other sign
        samples.append(gate.check(q, rates, k * 1_000_000))
    m = gate.measure(samples)
    assert m.count == 10 and m.stamp_ns == 4_500_000 and m.newest_ns == 9_000_000
    assert m.spread == pytest.approx(np.var(np.arange(10) * 1e-3), rel=1e-12)
    # body rates = Euler rates to first order here; the mean attitude is that of the mean time
    assert m.attitude == pytest.approx(tuple(0.1 + r * 4.5e-3 for r in rates), abs=2e-6)


def test_refusals_count_the_causes_since_the_last_accepted_sample_only():
    gate = ImuGate(max_rate=10.0)
    q = quaternion_from_euler(0.0, 0.0, 0.0)
    assert gate.refusals() == {}
    for k in range(3):
        assert gate.check(q, (200.0, 0, 0), k) is None
    assert gate.check(q, (math.nan, 0, 0), 3) is None
    assert gate.refusals() == {'rate_implausible': 3, 'non_finite': 1}
    assert gate.check(q, (0, 0, 0), 4) is not None
    assert gate.refusals() == {}
    assert gate.check(q, (200.0, 0, 0), 5) is None
    assert gate.refusals() == {'rate_implausible': 1}
    assert gate.dropped['rate_implausible'] == 4  # the totals are kept


def test_imu_and_reference_stamps_far_from_the_clock_are_refused_by_cause():
    now = 1_800_000_000 * 10 ** 9
    gate = ImuGate(stamp_tolerance=0.5)
    q = quaternion_from_euler(0, 0, 0)
    assert gate.check(q, (0, 0, 0), now - 2 * 10 ** 9, now) is None
    assert gate.check(q, (0, 0, 0), now + 3600 * 10 ** 9, now) is None
    assert gate.check(q, (0, 0, 0), now - 10 ** 8, now) is not None
    assert gate.dropped == {'stamp_too_old': 1, 'stamp_in_future': 1}
    buf = ReferenceBuffer(stamp_tolerance=0.5)
    assert not buf.add(0, (0.1, 0, 0), now)                           # a zero-based sim clock
    assert not buf.add(now - 10 * 10 ** 9, (0.1, 0, 0), now)          # 10 s old
    assert buf.add(now, (0.1, 0, 0), now) and buf.dropped['stamp_too_old'] == 2


def test_the_reference_preview_never_extrapolates_past_its_horizon():
    buf = ReferenceBuffer(max_angle=3.0, horizon=3)
    for k in range(3):  # a ramp of 1 rad/s, sampled at 100 Hz
        buf.add(k * 10 ** 7, (0.01 * k, 0.0, 0.0))
    late = buf.preview(10 * 10 ** 9, 0.01)                           # 10 s after the last
    for i in range(3):  # the first point 3 periods ahead, no more; the next ones T0 apart
        assert late.angles[i][0] == pytest.approx(0.02 + 0.03 + 0.01 * i, abs=1e-12)
    early = buf.preview(-3600 * 10 ** 9, 0.01)                       # an hour before
    assert early.angles[0][0] == pytest.approx(0.0, abs=1e-12)
    steep = ReferenceBuffer(max_angle=3.0, horizon=1000)
    for k in range(3):
        steep.add(k * 10 ** 7, (1.0 * k, 0.0, 0.0))
    assert max(abs(a[0]) for a in steep.preview(10 ** 9, 0.01).angles) == 3.0


def test_tick_monitor_counts_missed_ticks():
    mon = TickMonitor(0.01)
    for t in (0.0, 0.01, 0.02, 0.05, 0.06):
        mon.tick(t)
    assert mon.missed == 2 and mon.ticks == 5
    assert mon.percentiles()[2] == pytest.approx(0.03)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.0, 0.2), min_size=1, max_size=400), st.sampled_from([50, 90, 99]))
def test_tick_monitor_percentiles_are_the_sample_percentile_to_one_bin(periods, q):
    # All-flight percentiles from 10 µs bins: never below numpy's percentile of the same
    # periods (inverted CDF, no interpolation), at most one bin above it; the max exact.
    mon = TickMonitor(0.01)
    t = 0.0
    mon.tick(t)
    for dt in periods:
        t += dt
        mon.tick(t)
    # the recorded periods are differences of the running sum, as the node's clock gives them
    recorded = np.diff(np.concatenate(([0.0], np.cumsum(periods))))
    exact = float(np.percentile(recorded, q, method='inverted_cdf'))
    got = mon.percentile(q)
    if exact < 0.1 - TickMonitor.BIN:  # below the overflow bin (ten periods)
        assert exact - 1e-12 <= got <= exact + TickMonitor.BIN + 1e-12
    elif exact >= 0.1:  # in the overflow bin: the longest period stands for it
        assert got == pytest.approx(float(recorded.max()), abs=1e-12)
    assert mon.percentiles()[2] == pytest.approx(float(recorded.max()), abs=1e-12)
    assert mon.count == len(periods)


def test_check_change_rejects_unstable_with_the_radius_and_accepts_stable():
    values = {p.name: p.default for p in CONTROLLER_PARAMETERS}
    values.update(a1=(-0.7,) * 3, zeta=(-0.7,) * 3, discretization='zoh')
    paper = {'a1': (0.02,) * 3, 'zeta': (0.2,) * 3, 'discretization': 'euler'}
    exact = (1.0, 1.0)  # no inertia uncertainty: the model alone
    ok, reason, _, _ = check_change(values, paper, inertia_ratio=exact)
    assert not ok and 'spectral radius 3.006 >= 1' in reason and 'discretization euler' in reason
    assert check_change(values, paper, 'euler', inertia_ratio=exact)[0]  # the paper's own model
    ok, reason, model, gains = check_change(values, {'a1': (-0.5, -0.5, -0.5)}, 'zoh', 0.2)
    assert ok and gains.a1 == (-0.5,) * 3 and 'spectral radius 0.' in reason
    ok, reason, _, _ = check_change(values, {'model.izz': -1.0})
    assert not ok and 'model.izz' in reason


@pytest.mark.slow
def test_check_change_rejects_a_model_the_vehicle_in_use_does_not_match():
    from dtdo_attitude.params.nodes import controller_defaults

    values = controller_defaults()
    ok, reason, _, _ = check_change(values, {'model.ixx': 0.09}, 'zoh', 0.2)  # 3x roll inertia
    assert not ok and 'vehicle in use (0.03) at x0.333' in reason
    assert 'outside stability_check.inertia_ratio [0.67, 1.5]' in reason
    ok, reason, _, _ = check_change(values, {'model.ixx': 0.033}, 'zoh', 0.2)  # +10%: stable
    assert ok and 'spectral radius 0.' in reason


@pytest.mark.parametrize('ratio,accepted', [
    ((1.0, 1.0), True), ((0.67, 1.5), True), ((0.5, 2.0), False)])
def test_check_change_requires_stability_over_the_inertia_uncertainty_range(ratio, accepted):
    from dtdo_attitude.params.nodes import controller_defaults

    # a1 = zeta = -0.6 at 0.2 T0 delay: stable on the model and within +-50%, not at half
    manual = dict(controller_defaults(), gains='manual', **{'model.input_delay': 0.0})
    ok, reason, _, _ = check_change(manual, {'a1': (-0.6,) * 3, 'zeta': (-0.6,) * 3}, 'zoh',
                                    0.2, inertia_ratio=ratio)
    assert ok == accepted, reason
    if not accepted:
        assert 'spectral radius 1.013 >= 1 on inertia x0.5 of the model' in reason


@pytest.mark.slow
def test_check_change_covers_the_motor_time_constant():
    from dtdo_attitude.params.scenario import load_airframe
    from dtdo_attitude.params.table import ALL_PARAMETERS, CONTROLLER_PARAMETERS

    names = {p.name for p in CONTROLLER_PARAMETERS}
    flown = {**{p.name: p.default for p in CONTROLLER_PARAMETERS},
             **{k: ALL_PARAMETERS[k].coerce(v) for k, v in load_airframe('crazyflie').items()
                if k in names}, 'gains': 'auto'}
    ok, reason, _, _ = check_change(flown, {'model.motor_time_constant': 0.0}, 'zoh', 0.0)
    assert not ok and 'motor time constant 0.072 s' in reason
    ok, _, model, _ = check_change(flown, {'model.motor_time_constant': 0.08}, 'zoh', 0.0)
    assert ok and model.motor_time_constant == 0.08


@pytest.mark.parametrize('bandwidth,accepted', [(0.0, False), (1.0, True)])
def test_check_change_covers_the_observer_bandwidth(bandwidth, accepted):
    from dtdo_attitude.params.nodes import controller_defaults

    # a1 = zeta = -0.3 has a delay margin of 0.18 T0 with the exact estimate, below the
    # check's 0.2 T0; a 1 Hz Q-filter raises it to 0.52 T0 (stability.delay_margin).
    values = dict(controller_defaults(), a1=(-0.3,) * 3, zeta=(-0.3,) * 3, gains='manual')
    ok, reason, _, gains = check_change(values, {'observer.bandwidth': bandwidth}, 'zoh', 0.2,
                                        inertia_ratio=(1.0, 1.0))
    assert ok == accepted, reason
    if accepted:
        assert gains.observer_bandwidth == 1.0
    else:
        assert 'spectral radius 1.0' in reason


A, B, C, H = (1.0, 0.0, 0.0), (0.0, 2.0, 0.0), (0.0, 0.0, 3.0), (0.0, 0.0, 0.0)


@pytest.mark.parametrize('inbox,steps,expected', [
    ([], 4, [(H, 4)]),                                 # nothing new: the held command
    ([(10.0025, A)], 4, [(H, 2), (A, 2)]),             # arrived in step 2 of 0..3
    ([(10.0001, A)], 4, [(A, 4)]),                     # in the first step: all of it
    ([(10.0012, A), (10.0018, B)], 4, [(H, 1), (B, 3)]),  # same step: the later one
    ([(10.0005, A), (10.0031, C)], 4, [(A, 3), (C, 1)]),
    ([(10.0039, A)], 0, []),                           # an early wake: nothing to step
    ([(9.0, A), (11.0, B)], 4, [(A, 4)]),              # clock outliers clamp to the ends
])
def test_command_segments_act_from_the_step_each_command_arrived_in(inbox, steps, expected):
    assert command_segments(H, inbox, 10.0, 0.004, steps) == expected


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 8), st.lists(st.floats(0.0, 0.999), max_size=6))
def test_waking_once_for_several_steps_applies_what_waking_every_step_would(steps, fractions):
    # A plant woken every step (one-step intervals) and one woken once for all of them give
    # each step the same command.
    arrivals = sorted(fractions)
    inbox = [(f * steps * 1e-3, (float(i), 0.0, 0.0)) for i, f in enumerate(arrivals)]
    once = [u for u, n in command_segments(H, inbox, 0.0, steps * 1e-3, steps)
            for _ in range(n)]
    every, held = [], H
    for k in range(steps):
        mine = [(t, u) for t, u in inbox if k * 1e-3 <= t < (k + 1) * 1e-3]
        every += [u for u, n in command_segments(held, mine, k * 1e-3, 1e-3, 1)
                  for _ in range(n)]
        held = mine[-1][1] if mine else held
    assert once == every and len(once) == steps
