"""
Tests of the tick (ControlLoop): what flies, on the inputs real stacks deliver.

Flights go through :func:`dtdo_attitude.bench.liveloop.fly`, which ticks the
node's own loop against a simulated plant, Imu and clock; errors come from the
plant's truth.
"""

import math

import numpy as np
import pytest

from dtdo_attitude.bench.liveloop import EPOCH_NS, fly
from dtdo_attitude.core.euler import quaternion_from_euler
from dtdo_attitude.live.control_loop import ControlLoop, Flag, LoopOptions
from dtdo_attitude.live.loop import TickMonitor
from dtdo_attitude.params import scenario as sc
from dtdo_attitude.params.nodes import controller_defaults
from dtdo_attitude.sim.sensor import TimingSpec
from dtdo_attitude.sim.simulate import simulate

T0_NS = 10_000_000
LEVEL = quaternion_from_euler(0.0, 0.0, 0.0)


def _loop(**options):
    values = sc.resolve(dict(controller_defaults(), gains='manual'))
    return ControlLoop(*sc.build_core(values), LoopOptions(**options))


def _tick(loop, k, samples=True, ref=(0.0, 0.0, 0.0), stamp_lag=0):
    """Tick k of a loop fed one level sample and one reference per tick (or none)."""
    now_ns = EPOCH_NS + k * T0_NS
    imu = [(now_ns - stamp_lag, LEVEL, (0.0, 0.0, 0.0), now_ns * 1e-9)] if samples else []
    return loop.step(now_ns * 1e-9, now_ns, imu, [(now_ns, ref, now_ns * 1e-9)])


@pytest.mark.slow
def test_the_paper_scenario_through_the_tick_is_the_offline_simulation():
    # The paper's plant steps once per command and is measured at the next tick: the tick
    # then runs the paper's loop (the same law, observer and Euler model), with the reference
    # previewed from its samples (a quadratic through the last three, as the node does)
    # instead of the profile itself: the start differs (one and two samples are a hold and a
    # line), the post-fault tracking agrees to 1%.
    scen = sc.load('paper')
    live = fly(scen, options=LoopOptions(recovery_enabled=False))
    offline = simulate(scen)
    assert not live.diverged and np.all(live.flag == Flag.FLY)
    assert live.rms_after(10.0) == pytest.approx(offline.metrics().rms_error_post_fault,
                                                 rel=0.01)


@pytest.mark.parametrize('timing', [
    TimingSpec(rate=1000.0), TimingSpec(rate=100.0), TimingSpec(rate=100.0, jitter=0.01),
    TimingSpec(rate=250.0, drop=0.05), TimingSpec(rate=250.0, burst=5),
    TimingSpec(rate=50.0, latency=0.004)])
def test_the_imu_timing_is_never_read_as_a_disturbance(timing):
    # A constant moment fault on the continuous plant, a held reference: whatever the Imu's
    # rate, phase, jitter, drops or bursts, the estimate is the fault and the truth holds.
    scen = sc.load('paper', {'plant': 'continuous', 'discretization': 'zoh', 'a1': -0.7,
                             'zeta': -0.7, 'reference.type': 'hold',
                             'reference.amplitude': [0.2, -0.1, 0.3],
                             'initial.attitude': [0.2, -0.1, 0.3], 'disturbance.enabled': False,
                             'fault.onset_time': 0.5, 'fault.time_constant': 0.0,
                             'fault.magnitude': [2.0, -1.0, 0.5], 'duration': 3.0})
    flight = fly(scen, timing, LoopOptions(recovery_enabled=False), seed=4)
    estimate = flight.loop.controller.status.d2_hat_command
    assert estimate == pytest.approx((2.0, -1.0, 0.5), abs=1e-9)
    assert np.max(np.abs(flight.error[flight.t > 2.0])) < 1e-12  # measured: 1e-15


def test_ticks_without_a_new_sample_fly_the_prediction():
    loop = _loop()
    for k in range(5):
        assert _tick(loop, k).flag in (Flag.FLY, Flag.ZERO)
    res = _tick(loop, 5, samples=False)
    assert res.flag is Flag.PREDICT and res.reason is None
    assert _tick(loop, 6).flag is Flag.FLY and loop.predicted == 1


def _measured_stamps(loop):
    """Record the stamps the DTDO measures at (the real method still runs)."""
    stamps, measure = [], loop.controller.measure

    def spy(t_ns, attitude, rates):
        stamps.append(int(t_ns))
        measure(t_ns, attitude, rates)
    loop.controller.measure = spy
    return stamps


@pytest.mark.parametrize('spike, restarts', [(3.0, 2), (0.9, 0)])
def test_a_rate_clipped_to_max_rate_is_never_differenced_by_the_dtdo(spike, restarts):
    # A rate beyond max_rate is clipped to it: the sample measures the limit, not the rate,
    # and differenced it reads as a disturbance (on the paper's plant after an Imu gap under
    # its fault: thousands of N m). The DTDO starts afresh on such a sample and on the first
    # one back within the limit, and the estimate is the level vehicle's again: zero.
    loop = _loop(max_rate=1.0, recovery_enabled=False)
    for k in range(20):
        _tick(loop, k)
    before = loop.restarts
    now_ns = EPOCH_NS + 20 * T0_NS
    loop.step(now_ns * 1e-9, now_ns, [(now_ns, LEVEL, (spike, 0.0, 0.0), now_ns * 1e-9)],
              [(now_ns, (0.0, 0.0, 0.0), now_ns * 1e-9)])
    assert loop.gate.clipped == (1 if spike > 1.0 else 0)
    _tick(loop, 21)
    assert loop.restarts - before == restarts
    d1, d2 = loop.controller.estimate
    if restarts:  # a level vehicle at rest, measured afresh: no disturbance
        assert np.max(np.abs(np.concatenate([d1, d2]))) < 1e-12
    else:  # an in-range spike is a measurement: the DTDO reads it
        assert np.max(np.abs(d2)) > 1e-3


def _samples(stamps, now_ns):
    return [(t, LEVEL, (0.0, 0.0, 0.0), now_ns * 1e-9) for t in stamps]


@pytest.mark.parametrize('spacing_ms, window, fed', [
    (20, 0.0, [1, 2, 3, 4, 5]),   # a burst of 5 at 50 Hz: every sample, in order
    (10, 0.0, [1, 2, 3, 4, 5]),   # at 100 Hz: a period apart, every one still
    (1, 0.0, [5]),                # a 1 kHz Imu: the newest alone (no shorter difference)
    (6, 0.0, [2, 5]),             # 6 ms apart: those a period apart, then the newest
    (20, 0.03, [1, 2, 3, 'window']),  # imu_window: the older ones, then the window's mean
])
def test_a_burst_reaches_the_dtdo_sample_by_sample_never_closer_than_a_period(
        spacing_ms, window, fed):
    loop = _loop(imu_window=window)
    for k in range(3):
        _tick(loop, k)
    stamps = _measured_stamps(loop)
    now_ns = EPOCH_NS + 3 * T0_NS + 5 * spacing_ms * 1_000_000
    burst = [EPOCH_NS + 2 * T0_NS + i * spacing_ms * 1_000_000 for i in range(1, 6)]
    res = loop.step(now_ns * 1e-9, now_ns, _samples(burst, now_ns),
                    [(now_ns, (0.0, 0.0, 0.0), now_ns * 1e-9)])
    assert res.flag is Flag.FLY and not res.restarted
    kept = [t for t in burst if t >= burst[-1] - int(window * 1e9)]
    window_mean = kept[-1] + int(round(sum(t - kept[-1] for t in kept) / len(kept)))
    assert stamps == [window_mean if i == 'window' else burst[i - 1] for i in fed]


def test_a_burst_after_a_restart_primes_on_its_newest_sample_only():
    loop = _loop()
    stamps = _measured_stamps(loop)
    now_ns = EPOCH_NS + 10 * T0_NS
    burst = [now_ns - i * 20_000_000 for i in range(4, -1, -1)]
    assert loop.step(now_ns * 1e-9, now_ns, _samples(burst, now_ns), []).flag is Flag.ZERO
    loop.step(now_ns * 1e-9, now_ns, [], [(now_ns, (0.0, 0.0, 0.0), now_ns * 1e-9)])
    _tick(loop, 11)
    assert stamps and stamps[0] >= now_ns  # nothing from the burst before the observer began


def test_the_law_is_given_the_reference_at_the_instant_its_command_acts():
    # PX4 through uXRCE-DDS: a 30 ms modelled delay at a 250 Hz tick, a ramp reference
    # published at 100 Hz stamped when sent. The law's reference is the ramp 30 ms past
    # the tick, beyond the preview's 3-period (12 ms) horizon past the newest sample.
    values = sc.resolve(dict(controller_defaults(), gains='manual', sample_period=0.004,
                             **{'model.input_delay': 0.03}))
    loop = ControlLoop(*sc.build_core(values), LoopOptions())
    for k in range(40):  # ticks every 4 ms; the Imu and the reference every 10 ms
        now_ns = EPOCH_NS + k * 4_000_000
        ms = k * 4
        sent = [EPOCH_NS + ms * 1_000_000] if ms % 10 == 0 else \
            [EPOCH_NS + (ms // 10) * 10_000_000] if ms // 10 > (ms - 4) // 10 else []
        imu = [(t, LEVEL, (0.0, 0.0, 0.0), now_ns * 1e-9) for t in sent]
        refs = [(t, (0.5 * (t - EPOCH_NS) * 1e-9, 0.0, 0.0), now_ns * 1e-9) for t in sent]
        loop.step(now_ns * 1e-9, now_ns, imu, refs)
    ctrl = loop.controller  # the last tick at 156 ms, the newest reference sent at 150 ms
    x1, _ = ctrl.predict(now_ns + 30_000_000)
    law_reference = x1[0] - ctrl.status.tracking_error[0]
    assert law_reference == pytest.approx(0.5 * (0.156 + 0.03), abs=1e-9)


def test_a_stale_imu_gives_zero_torque_with_the_reason_then_a_fresh_observer():
    loop = _loop(state_timeout=0.05)
    for k in range(5):
        _tick(loop, k)
    flags = [_tick(loop, k, samples=False).flag for k in range(5, 12)]
    assert flags[:5] == [Flag.PREDICT] * 5 and flags[-1] is Flag.ZERO  # 50 ms, then zero
    assert loop.last.reason.startswith('imu stale: 70.0 ms > 50 ms')
    back = _tick(loop, 12)
    assert back.flag is Flag.FLY and back.restarted and loop.faults == 1


def test_a_stream_of_bursts_slower_than_the_state_timeout_is_named_with_the_fix():
    # Five samples 20 ms apart delivered together every 100 ms, the default 50 ms timeout:
    # the zero torque says so, and what to raise.
    loop = _loop(state_timeout=0.05)
    reasons = []
    for k in range(40):
        now_ns = EPOCH_NS + k * T0_NS
        burst = [now_ns - i * 20_000_000 for i in range(4, -1, -1)] if k % 10 == 0 else []
        res = loop.step(now_ns * 1e-9, now_ns, _samples(burst, now_ns),
                        [(now_ns, (0.0, 0.0, 0.0), now_ns * 1e-9)])
        reasons.append(res.reason or '')
    stale = [r for r in reasons if r.startswith('imu stale')]
    assert loop.diagnostics(None, TickMonitor(0.01))[2]['imu_samples_per_delivery'] == 5
    assert stale and stale[-1].endswith('(the imu came 5 samples at a time, 100 ms apart: '
                                        'raise state_timeout above that)')
    steady = _loop(state_timeout=0.05)  # one sample a tick, then silence: no such hint
    for k in range(5):
        _tick(steady, k)
    for k in range(5, 12):
        res = _tick(steady, k, samples=False)
    assert res.reason == 'imu stale: 70.0 ms > 50 ms'


def test_samples_stamped_long_before_the_tick_are_stale_by_their_stamps():
    loop = _loop(state_timeout=0.05)
    res = _tick(loop, 0, stamp_lag=80_000_000)  # arrived now, measured 80 ms ago
    assert res.flag is Flag.ZERO and 'imu stamps lag the clock' in res.reason


def test_a_requested_change_flies_from_the_next_tick_and_a_new_model_restarts():
    loop = _loop()
    for k in range(5):
        _tick(loop, k)
    model, gains = loop.controller.model, loop.controller.gains
    from dataclasses import replace
    loop.request(model, replace(gains, a1=(-0.6,) * 3))
    assert loop.controller.gains.a1 == (-0.7,) * 3  # not before a tick
    assert not _tick(loop, 5).restarted and loop.controller.gains.a1 == (-0.6,) * 3
    loop.request(replace(model, ixx=0.031), gains)
    assert _tick(loop, 6).restarted and loop.model.ixx == 0.031


def test_the_record_carries_the_ages_replay_needs():
    loop = _loop()
    now_ns, steady = EPOCH_NS, 1000.0  # the ROS clock, and the loop's steady clock
    loop.step(steady + 0.003, now_ns, [(now_ns - 1000, LEVEL, (0.0, 0.0, 0.0), steady + 0.001)],
              [(now_ns, (0.0, 0.0, 0.0), steady)])
    tick, imu, ref, flag, imu_age, ref_age = loop.record(steady + 0.003, now_ns)
    assert (tick, imu, ref) == (now_ns, now_ns - 1000, now_ns) and flag == loop.last.flag
    assert imu_age == pytest.approx(2_000_000, abs=2)
    assert ref_age == pytest.approx(3_000_000, abs=2)


def test_a_slow_imu_is_named_in_the_diagnostics():
    loop = _loop()
    monitor = TickMonitor(0.01)
    for k in range(0, 100, 8):  # a sample every 80 ms: 12.5 Hz
        for j in range(8):
            _tick(loop, k + j, samples=(j == 0))
    level, message, values = loop.diagnostics(None, monitor)
    assert values['imu_rate_hz'] == '12.5'
    assert level in ('WARN', 'ERROR')
    assert values['estimator_gains'] == [1.0, 1.0]   # whole measurements: the paper's DTDO


@pytest.mark.parametrize('gap', [0.2, 1.0])
def test_an_imu_gap_in_the_paper_scenario_does_not_lose_the_vehicle(gap):
    # The paper's Euler-angle plant under its fault (on from 3 s) loses the Imu at 5 s for
    # `gap`: the loop predicts, then commands zero; back, the Euler angles keep the branch the
    # model's prediction across the gap says (the paper's plant counts turns), each angle the
    # whole turns nearest the reference, and the DTDO starts afresh.
    scen = sc.load('paper', {'fault.onset_time': 3.0, 'duration': 10.0})
    flight = fly(scen, options=LoopOptions(recovery_enabled=False, max_rate=1000.0),
                 gaps=[(5.0, gap)])
    assert not flight.diverged
    late = flight.error[flight.t > 5.0 + gap + 1.0]
    assert np.max(np.abs(late)) < 1e-4
    assert math.isfinite(float(np.max(np.abs(flight.torque))))


def _fault_hold(**changes):
    """Return the paper model, continuous, held, with a constant fault and a 2 Hz Q-filter."""
    return sc.load('paper', {'plant': 'continuous', 'discretization': 'zoh', 'a1': -0.9,
                             'zeta': -0.9, 'observer.bandwidth': 2.0, 'reference.type': 'hold',
                             'reference.amplitude': [0.2, -0.1, 0.3],
                             'initial.attitude': [0.2, -0.1, 0.3], 'disturbance.enabled': False,
                             'fault.onset_time': 0.5, 'fault.time_constant': 0.0,
                             'fault.magnitude': [2.0, -1.0, 0.5], 'duration': 4.0, **changes})


def test_a_short_stale_gap_keeps_the_fault_estimate_a_long_one_starts_afresh():
    # 60 ms without an Imu (50 ms state_timeout): 10 ms of zero torque, then the DTDO again.
    # Kept, the estimate flies the fault at once; started afresh, the Q-filter takes its
    # time constant to rebuild it. Measured: peak 0.011 against 0.045 rad, RMS over the
    # second after 0.0043 against 0.021 rad (roll).
    flights = {warm: fly(_fault_hold(), TimingSpec(rate=100.0),
                         LoopOptions(recovery_enabled=False, warm_restart=warm),
                         gaps=[(2.5, 0.06)], seed=4) for warm in (0.5, 0.0)}
    peaks = {w: np.max(np.abs(f.error[f.t > 2.56]), axis=0) for w, f in flights.items()}
    assert np.all(peaks[0.5] < 0.4 * peaks[0.0]), peaks
    assert (flights[0.5].loop.warm_restarts, flights[0.0].loop.warm_restarts) == (1, 0)
    assert flights[0.5].loop.restarts == flights[0.0].loop.restarts  # both restarted


@pytest.mark.parametrize('gap_ticks, kept', [(7, True), (60, False)])
def test_the_estimate_is_kept_across_a_gap_no_longer_than_warm_restart(gap_ticks, kept):
    loop = _loop(state_timeout=0.05, warm_restart=0.3)
    for k in range(5):
        _tick(loop, k)
    loop.controller.estimate = loop.controller._filtered = ((0.1, 0.2, 0.3), (0.4, 0.5, 0.6))
    for k in range(5, 5 + gap_ticks):
        _tick(loop, k, samples=False)
    assert loop.last.flag is Flag.ZERO
    back = _tick(loop, 5 + gap_ticks)
    assert back.flag is Flag.FLY and back.restarted and loop.last_restart_warm is kept
    held = ((0.1, 0.2, 0.3), (0.4, 0.5, 0.6)) if kept else ((0.0,) * 3, (0.0,) * 3)
    assert loop.controller.estimate == held


def _trial_flight(changes, bound, window=3.0):
    """Fly the hummingbird's waves; at 2 s put ``changes`` on trial; return (result, trial)."""
    values = {**controller_defaults(), **sc.load_airframe('hummingbird')}
    trial_core = sc.build_core({**values, **changes})
    s = sc.load('airframe', {'duration': 8.0, 'fault.type': 'none'}, 'hummingbird')
    trials = []

    def hook(loop):
        step = loop.step

        def wrapped(now, now_ns, *args):
            if not trials and now >= 2.0:
                trials.append(loop.trial_gains(*trial_core, window, bound, 'tuned.yaml'))
            return step(now, now_ns, *args)
        loop.step = wrapped
    res = fly(s, TimingSpec(rate=250.0), controller=hook, transport=0.003)
    return res, trials[0]


def test_a_gain_trial_that_loses_the_reference_flies_the_previous_gains_back():
    # Slow poles (a1 0.9) lag the 0.2 rad waves: past the 0.02 rad bound within a second,
    # and the loop flies what it flew before; the plant's truth comes back to the
    # reference (the shipped design holds 5e-3 before the trial).
    res, trial = _trial_flight({'gains': 'manual', 'a1': (0.9, 0.9, 0.9)}, 0.02)
    assert trial.state == 'reverted' and 'tune.revert_error 0.02' in trial.reason
    assert res.loop.controller.gains == trial.previous[1]
    assert res.loop.model == trial.previous[0]
    error = np.abs(res.attitude - res.reference)
    assert np.max(error[res.t > 6.0]) < 0.01
    assert not np.any(res.flag == Flag.RECOVERY)


def test_a_gain_trial_that_holds_is_kept_and_flies_on():
    # The shipped design from inertia 5% high: it holds the 0.02 rad bound for the window.
    ixx, iyy = (sc.load_airframe('hummingbird')[k] for k in ('model.ixx', 'model.iyy'))
    res, trial = _trial_flight({'model.ixx': 1.05 * ixx, 'model.iyy': 1.05 * iyy}, 0.02)
    assert trial.state == 'kept' and 'held 3 s' in trial.reason, trial.reason
    assert res.loop.model.ixx == pytest.approx(1.05 * ixx, rel=1e-12)
    assert trial.worst < 0.02


@pytest.mark.slow
def test_the_estimator_blend_lowers_what_noise_costs_through_a_jittered_100_hz_imu():
    # The paper's gains on the paper's vehicle (continuous plant), 1 mrad / 10 mrad/s noise,
    # an asynchronous 100 Hz Imu with one period of jitter: 3.9e-3 rad RMS after the fault
    # taking whole measurements, 1.2e-3 taking 30% of each (measured).
    rms = {}
    for gain in (1.0, 0.3):
        s = sc.load('paper', {'plant': 'continuous', 'discretization': 'zoh',
                              'noise.angle_std': 1e-3, 'noise.rate_std': 1e-2,
                              'observer.bandwidth': 8.0, 'estimator.angle_gain': gain,
                              'estimator.rate_gain': gain})
        r = fly(s, TimingSpec(rate=100.0, jitter=0.01), LoopOptions(), seed=0)
        assert not r.diverged
        rms[gain] = float(np.max(r.rms_after(s.fault_time + 1.0)))
    assert rms[0.3] < 0.5 * rms[1.0], rms
