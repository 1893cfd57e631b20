"""Acceptance of the offline simulator on the paper scenario (30 s, fault at 10 s)."""

import numpy as np
import pytest

from dtdo_attitude.params import scenario as sc
from dtdo_attitude.sim.simulate import simulate


@pytest.fixture(scope='module')
def runs():
    out = {}
    for key, ov in {'euler': {}, 'euler_none': {'use_observer': False},
                    'cont_euler': {'plant': 'continuous'},
                    'cont_zoh': {'plant': 'continuous', 'discretization': 'zoh'},
                    'cont_zoh_none': {'plant': 'continuous', 'discretization': 'zoh',
                                      'use_observer': False}}.items():
        out[key] = simulate(sc.load('paper', ov)).metrics()
    return out


def test_paper_plant_reproduces_paper_accuracy_with_observer(runs):
    m = runs['euler']
    assert not m.diverged and m.fault_time == 10.0 and m.duration == 30.0
    rms = m.rms_error_post_fault
    assert rms[0] <= 2e-5 and rms[1] <= 2e-5 and rms[2] <= 3e-5
    assert m.spectral_radius == pytest.approx(0.2, abs=1e-9)


def test_paper_comparison_without_observer_is_100x_worse_on_every_axis(runs):
    ratio = np.divide(runs['euler_none'].rms_error_post_fault, runs['euler'].rms_error_post_fault)
    assert np.all(ratio >= 100.0), ratio


def test_paper_gains_on_continuous_plant_diverge_and_analysis_agrees(runs):
    m = runs['cont_euler']
    assert m.diverged
    assert m.spectral_radius == pytest.approx(3.0, abs=0.05)
    assert m.rms_error_post_fault is None  # never reached the fault: null, not NaN


def test_zoh_discretization_is_paper_accurate_on_the_continuous_plant(runs):
    m = runs['cont_zoh']
    assert not m.diverged
    rms = m.rms_error_post_fault
    assert rms[0] <= 2e-5 and rms[1] <= 2e-5 and rms[2] <= 3e-5
    ratio = np.divide(runs['cont_zoh_none'].rms_error_post_fault, rms)
    assert np.all(ratio >= 100.0), ratio


def test_metrics_json_has_the_contract_keys_in_order(runs):
    from dtdo_attitude.analysis.metrics import KEYS
    d = runs['euler'].to_dict()
    assert tuple(d) == KEYS
    assert all(len(d[k]) == 3 for k in KEYS if k.startswith(('rms', 'max')))


def test_estimate_tracks_the_fault_on_the_paper_plant():
    r = simulate(sc.load('paper', {'duration': 20.0}))
    late = r.t >= 15.0
    err = np.abs(r.d2_true[late] - r.d2_hat[late])
    assert np.max(err) < 0.02  # one-step lag of a 5-unit fault settling at 1/s
    assert np.mean(r.d2_hat[late], axis=0) == pytest.approx((4.97, 4.97, 4.97), abs=0.05)


def test_input_delay_on_continuous_plant_follows_the_analysis():
    base = {'plant': 'continuous', 'discretization': 'zoh', 'duration': 3.0,
            'fault.onset_time': 1.0}
    slow = {'a1': -0.7, 'zeta': -0.7}
    ok = simulate(sc.load('paper', {**base, **slow, 'input_delay': 0.3}))
    bad = simulate(sc.load('paper', {**base, 'input_delay': 0.3}))  # paper gains: margin 0.08
    assert not ok.diverged and ok.spectral_radius < 1.0
    assert bad.diverged and bad.spectral_radius > 1.0


def test_sensor_noise_is_seeded_and_reproducible():
    ov = {'plant': 'continuous', 'discretization': 'zoh', 'duration': 2.0,
          'noise.angle_std': 1e-4, 'seed': 7}
    a = simulate(sc.load('paper', ov))
    b = simulate(sc.load('paper', ov))
    c = simulate(sc.load('paper', {**ov, 'seed': 8}))
    assert np.array_equal(a.command, b.command)
    assert not np.array_equal(a.command, c.command)
