"""Tests of the vectorized simulator (faults, delay, mismatch, figures)."""

import numpy as np
import pytest

from dtdo_attitude.core.exceptions import ScenarioError
from dtdo_attitude.params import scenario as sc
from dtdo_attitude.sim import build
from dtdo_attitude.bench.baselines import make
from dtdo_attitude.sim.batch import ADDITIVE, LOSS, STUCK, Conditions, simulate_batch
from dtdo_attitude.core.model import QuadModel
from dtdo_attitude.sim.simulate import simulate

M = QuadModel()


@pytest.mark.slow
def test_batch_run_matches_the_scalar_simulator_on_the_paper_scenario():
    r = simulate_batch(make('dtdo', M, {'a1': 0.02, 'zeta': 0.2}), M,
                       Conditions.nominal(1, fault_type=ADDITIVE, fault_magnitude=[[5, 5, 5]]),
                       30.0)
    scalar = simulate(sc.load('paper', {'plant': 'continuous',
                                        'discretization': 'zoh'})).metrics()
    assert np.allclose(r.rms_post[0], scalar.rms_error_post_fault, rtol=1e-6)
    assert np.allclose(r.rms_pre[0], scalar.rms_error_pre_fault, rtol=1e-6)


@pytest.mark.slow
def test_runs_in_one_batch_are_independent():
    cond = Conditions.nominal(3, fault_type=[0, ADDITIVE, LOSS],
                              fault_magnitude=[[0, 0, 0], [5, 5, 5], [0.5, 0, 0]],
                              fault_onset=3.0)
    both = simulate_batch(make('dtdo', M), M, cond, 6.0)
    alone = simulate_batch(make('dtdo', M), M, cond.take([1]), 6.0)
    assert np.allclose(both.rms_post[1], alone.rms_post[0], rtol=1e-12)


@pytest.mark.slow
def test_delay_beyond_the_margin_and_stuck_actuator_are_reported():
    cond = Conditions.nominal(2, delay=[0.0, 0.3], fault_onset=np.inf)
    r = simulate_batch(make('dtdo', M, {'a1': 0.02, 'zeta': 0.2}), M, cond, 3.0)
    assert not r.diverged[0] and r.rms_pre[1].max() > 100 * r.rms_pre[0].max()
    stuck = Conditions.nominal(1, fault_type=STUCK, fault_axes=[[True, False, False]],
                               fault_onset=2.0)
    s = simulate_batch(make('dtdo', M), M, stuck, 6.0)
    assert np.isinf(s.recovery_time[0]) and s.peak_post[0, 0] > 1e-2


def test_recovery_time_after_a_step_fault():
    cond = Conditions.nominal(1, fault_type=ADDITIVE, fault_magnitude=[[3, 3, 3]],
                              fault_time_constant=0.0, fault_onset=5.0,
                              disturbance_amplitude=0.0)
    r = simulate_batch(make('dtdo', M), M, cond, 8.0)
    assert 0.0 < r.recovery_time[0] < 0.5


@pytest.mark.slow
def test_inertia_mismatch_changes_the_plant_not_the_controller():
    cond = Conditions.nominal(2, inertia_scale=[1.0, 1.2], fault_onset=np.inf)
    r = simulate_batch(make('dtdo', M), M, cond, 5.0)
    assert not r.diverged.any() and not np.allclose(r.rms_pre[0], r.rms_pre[1])


def test_a_runs_noise_does_not_depend_on_its_batch():
    base = dict(noise_angle=1e-3, noise_rate=1e-2, fault_onset=np.inf)
    four = Conditions.nominal(4, run_id=[0, 1, 2, 3], **base)
    r4 = simulate_batch(make('dtdo', M), M, four, 2.0, seed=3)
    r1 = simulate_batch(make('dtdo', M), M, four.take([2]), 2.0, seed=3)
    assert np.array_equal(r4.rms_pre[2], r1.rms_pre[0])
    assert not np.array_equal(r4.rms_pre[1], r4.rms_pre[2])


@pytest.mark.parametrize('overrides', [
    {},                                                            # the paper's additive fault
    {'fault.type': 'loss_of_effectiveness', 'fault.magnitude': [0.5, 0.0, 0.2]},
    {'fault.type': 'stuck', 'fault.magnitude': [0.3, 0.0, 0.0],
     'fault.axes': [True, False, False]},
    {'fault.type': 'additive', 'fault.time_constant': 0.0, 'fault.onset_time': 2.0},
    {'fault.type': 'none', 'disturbance.step': [3.0, -2.0, 1.0], 'fault.onset_time': 2.5},
    {'disturbance.enabled': False},
    {'noise.angle_std': 1e-3, 'noise.rate_std': 1e-2, 'seed': 7},
    {'input_delay': 0.3},
    {'input_delay': 1.45, 'a1': -0.9, 'zeta': -0.9, 'use_observer': False},
    {'plant.inertia_scale': 1.2, 'noise.angle_std': 1e-4, 'input_delay': 0.25},
])
def test_dtdo_sim_and_a_one_run_batch_give_the_same_trajectory(overrides):
    base = {'plant': 'continuous', 'discretization': 'zoh', 'a1': -0.7, 'zeta': -0.7,
            'duration': 4.0, 'fault.onset_time': 1.5}
    scen = sc.load('paper', {**base, **overrides})
    single = simulate(scen)
    g = scen.gains
    ctrl = make('dtdo' if g.use_observer else 'dtdo_none', scen.model,
                {'a1': g.a1[0], 'zeta': g.zeta[0]})
    batch = simulate_batch(ctrl, scen.model, Conditions.from_scenario(scen), scen.duration,
                           command_limit=np.inf, seed=scen.seed, history=True)
    assert not single.diverged and not batch.diverged[0]
    err = batch.history['error'][:, 0, :]
    assert np.max(np.abs(err - single.tracking_error)) < 1e-12
    assert np.max(np.abs(batch.history['command'][:, 0, :] - single.command)) < 1e-9


def test_conditions_refuse_what_the_batch_engine_does_not_model():
    with pytest.raises(ScenarioError, match='continuous or rigid_body plant'):
        Conditions.from_scenario(sc.load('paper'))
    with pytest.raises(ScenarioError, match='one amplitude'):
        Conditions.from_scenario(sc.load('paper', {'plant': 'continuous',
                                                   'disturbance.amplitudes': [0.1, 0.2]}))


@pytest.mark.parametrize('overrides', [
    {},
    {'noise.angle_std': 1e-4, 'noise.rate_std': 1e-3, 'input_delay': 0.3},
    {'rotor_fault.loss': [0.3, 0.0, 0.0, 0.0], 'fault.type': 'none', 'plant.inertia_scale': 1.1},
])
def test_a_one_run_rigid_body_batch_is_dtdo_sim_on_the_rigid_body(overrides):
    scen = sc.load('airframe', {'duration': 3.0, 'fault.onset_time': 1.0, **overrides},
                   'hummingbird')
    single = simulate(scen)
    g = scen.gains
    ctrl = make('dtdo', scen.model, {'a1': g.a1[0], 'zeta': g.zeta[0],
                                     'lag_compensation': g.lag_compensation,
                                     'observer_bandwidth': g.observer_bandwidth})
    # The batch scales the nominal airframe per run, as the scenario scaled its own.
    nominal = sc.load('airframe', {'duration': 3.0}, 'hummingbird').airframe
    batch = simulate_batch(ctrl, scen.model, Conditions.from_scenario(scen), scen.duration,
                           build.reference(scen.reference), np.asarray(g.command_limit),
                           seed=scen.seed, history=True, airframe=nominal)
    err = batch.history['error'][:, 0, :]
    assert not batch.diverged[0]
    assert np.max(np.abs(err - single.tracking_error)) < 1e-12


@pytest.mark.slow
def test_rigid_body_runs_in_one_batch_equal_the_runs_alone():
    scen = sc.load('airframe', {'duration': 2.0, 'fault.onset_time': 1.0}, 'crazyflie')
    cond = Conditions.nominal(3, delay=[0.0, 0.2, 0.35], inertia_scale=[1.0, 0.9, 1.15],
                              noise_angle=[0.0, 1e-4, 0.0], fault_onset=1.0,
                              disturbance_amplitude=0.0, run_id=[0, 1, 2],
                              rotor_loss=[[0, 0, 0, 0], [0.2, 0, 0, 0], [0, 0, 0.1, 0]])
    lim = np.asarray(scen.gains.command_limit)

    def run(c):
        ctrl = make('dtdo', scen.model, {'a1': -0.85, 'zeta': -0.85, 'lag_compensation': 0.6})
        return simulate_batch(ctrl, scen.model, c, 2.0, build.reference(scen.reference),
                              lim, history=True, airframe=scen.airframe)

    both = run(cond)
    for i in range(3):
        alone = run(cond.take([i]))
        # One run takes the plain-float path, three runs the array path: the same equations,
        # different rounding (1e-10 rad after 2 s of a 1e-4 rad error).
        assert np.max(np.abs(both.history['error'][:, i] - alone.history['error'][:, 0])) < 1e-9


def _stream(rate=100.0, latency=0.0, jitter=0.0, drop=0.0, start=0.0):
    from dtdo_attitude.sim.sensor import TimingSpec

    return TimingSpec(rate=rate, latency=latency, jitter=jitter, drop=drop), 3, start


def test_an_imu_in_phase_with_the_tick_is_the_engine_measuring_on_the_tick():
    m = QuadModel()
    cond = Conditions.nominal(2, fault_onset=5.0, fault_type=ADDITIVE,
                              fault_magnitude=[[5.0, 5.0, 5.0]] * 2, noise_angle=1e-4,
                              noise_rate=1e-3)
    on_tick = simulate_batch(make('dtdo', m), m, cond, 8.0, seed=2)
    stream = simulate_batch(make('dtdo', m), m, cond, 8.0, seed=2, imu=_stream())
    np.testing.assert_allclose(stream.rms_post, on_tick.rms_post, rtol=1e-12, atol=0)


def test_each_tick_measures_the_newest_delivered_sample_at_its_instant():
    from dtdo_attitude.sim.batch import _Sampler
    from dtdo_attitude.sim.noise import SensorNoise

    sampler = _Sampler(_stream(start=0.0037, latency=0.002), SensorNoise(0.0, 0.0))
    slope = np.array([[1.0, 2.0, 3.0]])
    got = [sampler.at(t, slope * t, -slope * t) for t in np.arange(5) * 0.01]
    # Samples at 3.7, 13.7, 23.7 ms reach the controller 2 ms later; a tick before the
    # first delivery holds the state at rest.
    assert [g[2] for g in got] == pytest.approx([0.0, 0.0037, 0.0137, 0.0237, 0.0337],
                                                abs=1e-12)
    for x1, x2, instant in got:
        np.testing.assert_allclose(x1, slope * instant, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(x2, -slope * instant, rtol=1e-12, atol=1e-15)


def test_the_dtdo_is_told_each_samples_instant_and_rejects_the_fault_through_the_stream():
    from dtdo_attitude.bench.baselines import BatchDtdo

    m = QuadModel()
    cond = Conditions.nominal(1, fault_onset=10.0, fault_type=ADDITIVE,
                              fault_magnitude=[[5.0, 5.0, 5.0]])
    imu = _stream(latency=0.004, jitter=0.009, drop=0.007, start=0.0037)
    told = simulate_batch(BatchDtdo(m), m, cond, 20.0, imu=imu)

    class Untold(BatchDtdo):  # flies the same samples as if measured on the tick
        def __setattr__(self, key, value):
            super().__setattr__(key, None if key == 'sample_instant' else value)

    blind = simulate_batch(Untold(m), m, cond, 20.0, imu=imu)
    # Measured 2026-12-18: 8.8e-4 rad (yaw) told the instants, 0.17 rad without them.
    assert told.rms_post.max() < 1e-3 and not told.diverged[0]
    assert blind.rms_post.max() > 1.5 * told.rms_post.max()
