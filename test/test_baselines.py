"""Tests of the batched controllers: DTDO equivalence and every baseline flying."""

import numpy as np
import pytest

from dtdo_attitude.params import scenario as sc
from dtdo_attitude.bench.baselines import CONTROLLERS, BatchDtdo, ScalarAdapter, make
from dtdo_attitude.sim.batch import Conditions, simulate_batch
from dtdo_attitude.core.exceptions import ParameterError
from dtdo_attitude.core.model import QuadModel
from dtdo_attitude.sim.simulate import simulate


def test_q_filter_is_the_stated_first_order_low_pass_of_the_estimate():
    from dtdo_attitude.core.controller import DtdoController, DtdoGains
    from dtdo_attitude.core.types import AttitudeState, ReferencePreview

    m, rng = QuadModel(), np.random.default_rng(4)
    # Without feeding the estimate to the law the commands, hence the raw estimates, agree.
    raw = DtdoController(m, DtdoGains(use_observer=False, discretization='zoh'))
    low = DtdoController(m, DtdoGains(use_observer=False, discretization='zoh',
                                      observer_bandwidth=5.0))
    q = np.exp(-2 * np.pi * 5.0 * m.sample_period)
    f = np.zeros(3)
    for _ in range(50):
        s = AttitudeState(tuple(rng.normal(0, 1e-3, 3)), tuple(rng.normal(0, 1e-2, 3)))
        ref = ReferencePreview.hold((0.0, 0.0, 0.0))
        assert raw.update(s, ref) == pytest.approx(low.update(s, ref), abs=1e-12)
        f = q * f + (1 - q) * np.array(raw.status.d2_hat)
        assert np.allclose(low.status.d2_hat, f, atol=1e-15)


@pytest.mark.slow
def test_q_filter_trades_noise_for_fault_tracking():
    from dtdo_attitude.sim.batch import ADDITIVE

    m = QuadModel()
    cond = Conditions.concat([
        Conditions.nominal(1, fault_onset=10.0, noise_angle=1e-3, noise_rate=1e-2),
        Conditions.nominal(1, fault_onset=10.0, fault_type=ADDITIVE,
                           fault_magnitude=[[5.0, 5.0, 5.0]])])
    out = {bw: simulate_batch(BatchDtdo(m, observer_bandwidth=bw), m, cond, 20.0, seed=1)
           for bw in (0.0, 5.0)}
    noise = {bw: r.rms_post[0].max() for bw, r in out.items()}
    fault = {bw: r.rms_post[1].max() for bw, r in out.items()}
    assert noise[5.0] < 0.85 * noise[0.0]   # measured 5.9e-4 against 7.3e-4 rad
    assert fault[5.0] > 2.0 * fault[0.0]    # measured 8.0e-4 against 2.2e-4 rad


@pytest.mark.parametrize('bandwidth', [0.0, 8.0])
def test_batched_dtdo_equals_the_core_controller_to_1e12(bandwidth):
    scen = sc.load('paper', {'plant': 'continuous', 'discretization': 'zoh', 'a1': -0.6,
                             'zeta': -0.4, 'duration': 12.0, 'observer.bandwidth': bandwidth,
                             'noise.angle_std': 1e-4})
    core = simulate(scen)
    adapter = ScalarAdapter(BatchDtdo(scen.model, a1=-0.6, zeta=-0.4,
                                      observer_bandwidth=bandwidth), scen.model)
    batched = simulate(scen, controller=adapter)
    assert np.max(np.abs(core.command - batched.command)) < 1e-9
    assert np.max(np.abs(core.tracking_error - batched.tracking_error)) < 1e-12


@pytest.mark.parametrize('name', CONTROLLERS)
def test_every_controller_on_its_default_gains_tracks_the_nominal_scenario(name):
    m = QuadModel()
    res = simulate_batch(make(name, m), m, Conditions.nominal(1, fault_onset=np.inf), 15.0)
    assert not res.diverged[0]
    assert np.max(res.rms_pre) < 5e-2


def test_unknown_controller_is_named():
    with pytest.raises(ParameterError, match="controller: expected one of .*got 'lqr'"):
        make('lqr', QuadModel())


def test_pid_anti_windup_stops_integrating_into_saturation():
    m = QuadModel()
    pid = make('pid', m, {'ki_rate': 100.0}, command_limit=1.0)
    pid.reset(1)
    ref = np.zeros((3, 1, 3))
    ref[:, 0, 0] = 1.0  # large step: the roll command saturates
    for _ in range(50):
        u = np.clip(pid.update(np.zeros((1, 3)), np.zeros((1, 3)), ref, np.zeros((3, 1, 3))),
                    -1, 1)
        pid.applied(u)
    frozen = pid.integ[0, 0]
    for _ in range(50):
        pid.update(np.zeros((1, 3)), np.zeros((1, 3)), ref, np.zeros((3, 1, 3)))
        pid.applied(np.clip(u, -1, 1))
    assert pid.integ[0, 0] == frozen  # no further growth while saturated


@pytest.mark.slow
def test_gains_can_differ_per_run_in_one_batch():
    m = QuadModel()
    ctrl = make('ladrc', m, {'omega_c': np.array([5.0, 20.0]), 'omega_o': np.array([30., 30.])})
    res = simulate_batch(ctrl, m, Conditions.nominal(2, fault_onset=np.inf), 8.0)
    assert res.rms_pre[1].max() < res.rms_pre[0].max()  # faster controller tracks better


REJECTORS = ('dtdo', 'dtdo_q', 'pid', 'indi', 'ladrc', 'dtdo_default')


def _constant_fault(name, gains):
    from dtdo_attitude.bench.benchmark import constant_fault_run

    # 20% of the authority, a step at 1 s, 5 s in all (the benchmark's admissibility run).
    return constant_fault_run(name, {k: np.array([v]) for k, v in gains.items()})


@pytest.mark.parametrize('name', REJECTORS)
def test_every_controller_rejects_a_constant_fault_within_its_authority(name):
    from dtdo_attitude.bench.benchmark import rejects_constant_fault, tuned_gains

    gains = tuned_gains()[name]  # the gains BENCHMARKS.md reports
    res = _constant_fault(name, gains)  # 20% of the authority, a step at 1 s
    t, e = res.history['t'], np.abs(res.history['error'][:, 0, :])
    assert not res.diverged[0]
    assert np.max(np.abs(res.history['command'][t >= 4.0])) < 30.0  # off the limit by then
    assert np.max(e[t >= 1.0 + 3.0]) < 1e-4, np.max(e[t >= 4.0], axis=0)  # within 3 s
    assert np.max(e[(t >= 1.0) & (t < 1.5)]) > 1e-4  # the fault did push it off first
    assert rejects_constant_fault(name, {k: np.array([v]) for k, v in gains.items()})[0]


def test_without_its_observer_the_law_keeps_a_steady_error_under_a_constant_fault():
    from dtdo_attitude.bench.benchmark import rejects_constant_fault, tuned_gains

    gains = tuned_gains()['dtdo_none']  # the ablation: no integral action
    res = _constant_fault('dtdo_none', gains)
    e = np.abs(res.history['error'][-50:, 0, :])
    assert np.min(e) > 1e-3 and np.ptp(e, axis=0).max() < 0.1 * np.min(e)
    assert not rejects_constant_fault('dtdo_none',
                                      {k: np.array([v]) for k, v in gains.items()})[0]


@pytest.mark.parametrize('cutoff,gain', [(20.0, 1.0 / np.sqrt(2.0)), (5.0, None)])
def test_pid_filters_are_px4s_butterworth_low_pass(cutoff, gain):
    from dtdo_attitude.bench.baselines import _Biquad

    t0 = 1.0 / 800.0
    f = _Biquad(np.array(cutoff), t0)
    f.reset(np.zeros(1))
    t = np.arange(8000) * t0
    x = np.sin(2 * np.pi * 20.0 * t)
    y = np.array([f.step(np.array([v]))[0] for v in x])
    amp = np.max(np.abs(y[4000:]))
    if gain is None:  # a quarter of the frequency: -24 dB past the cutoff (2nd order)
        assert amp < 0.08
    else:  # -3 dB at the cutoff, to the bilinear transform's prewarping
        assert amp == pytest.approx(gain, rel=0.02)
    step = _Biquad(np.array(cutoff), t0)
    out = [step.step(np.ones(1))[0] for _ in range(4000)]
    assert out[-1] == pytest.approx(1.0, abs=1e-9)  # unit gain at DC


def test_pid_filter_at_or_past_half_the_sample_rate_is_off_as_px4_does():
    from dtdo_attitude.bench.baselines import _Biquad

    f = _Biquad(np.array([60.0, 0.0]), 0.01)  # 60 Hz at 100 Hz; 0 = off
    x = np.array([0.3, -2.0])
    assert np.array_equal(f.step(x), x)


def test_pid_i_factor_stops_integrating_at_400_degrees_per_second_of_error():
    m = QuadModel()
    pid = make('pid', m, {'ki_rate': 100.0, 'kp_att': 0.0, 'ref_rate_ff': 1.0,
                          'rate_limit': 100.0})
    pid.reset(1)
    rate = np.zeros((3, 1, 3))
    rate[:, 0, 0] = np.radians(400.0)
    for _ in range(5):
        pid.applied(pid.update(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((3, 1, 3)), rate))
    assert abs(pid.integ[0, 0]) < 1e-12
    rate[:, 0, 0] = np.radians(100.0)  # 1 - (1/4)^2 of the gain
    pid.update(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((3, 1, 3)), rate)
    assert pid.integ[0, 0] == pytest.approx(100.0 * np.radians(100.0) * 0.01 * (1 - 1 / 16),
                                            rel=1e-9)
