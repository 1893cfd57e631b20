"""
The shipped airframes: cited files that load, limits that match the mixer, and offline flight.

The airframe scenario (config/scenarios/airframe.yaml): roll and pitch (1 - cos)
waves peaking at 0.2 rad at 0.5 and 0.35 Hz, yaw an erf to 0.5 rad, an additive
moment fault of 10% of each axis' authority rising from 5 s.
"""

import os

import numpy as np
import pytest

from dtdo_attitude.bench.baselines import BatchPid, ScalarAdapter
from dtdo_attitude.core.exceptions import DtdoError
from dtdo_attitude.params import scenario as sc
from dtdo_attitude.sim.simulate import simulate

pytestmark = pytest.mark.slow  # whole flights and tuning runs: make test, not test-fast

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAGGING = ['crazyflie', 'px4_sih', 'hummingbird']


def _post_rms(result, start=6.0):
    assert not result.diverged, result.message
    e = result.tracking_error[result.t >= start]
    return np.sqrt(np.mean(e * e, axis=0))


def test_every_shipped_airframe_loads_and_is_cited():
    assert sc.airframe_names() == ['crazyflie', 'hummingbird', 'paper', 'px4_sih']
    for name in sc.airframe_names():
        text = open(os.path.join(ROOT, 'config', 'airframes', f'{name}.yaml')).read()
        assert text.startswith('#') and ('Source' in text or 'Table 1' in text or 'PX4' in text)
        sc.load('paper', {}, name)


@pytest.mark.parametrize('name', LAGGING)
def test_command_limit_is_the_moment_the_mixer_has_around_hover(name):
    s = sc.load('airframe', {}, name)
    limits = s.airframe.moment_limits()
    arm = s.model.arm_length
    derived = (limits[0] / arm, limits[1] / arm, limits[2])
    assert s.gains.command_limit == pytest.approx(derived, rel=1e-4)


def test_the_paper_airframe_leaves_the_paper_reproduction_unchanged():
    plain = simulate(sc.load('paper')).metrics()
    on_paper = simulate(sc.load('paper', {}, 'paper')).metrics()
    assert on_paper.rms_error_post_fault == pytest.approx(plain.rms_error_post_fault, rel=1e-12)
    assert plain.rms_error_post_fault[0] == pytest.approx(1.2489e-5, rel=1e-3)


@pytest.mark.parametrize('text,match', [
    ('/**:\n  ros__parameters:\n    plant: rigid_body\n    sample_period: 0.01\n'
     '    model: {arm_length: 0.1, ixx: -0.01, iyy: 0.01, izz: 0.02, motor_time_constant: 0.02}\n'
     '    airframe: {mass: 0.5}\n'
     '    rotor: {k_f: 5.0e-6, k_m: 1.0e-7, w_min: 0.0, w_max: 1500.0}\n'
     '    command_limit: [1.0, 1.0, 0.1]\n', 'model.ixx'),
    ('/**:\n  ros__parameters:\n    plant: rigid_body\n    sample_period: 0.01\n'
     '    model: {arm_length: 0.1, ixx: 0.01, iyy: 0.01, izz: 0.02, motor_time_constant: 0.02}\n'
     '    airframe: {mass: 0.5}\n'
     '    rotor: {k_f: 5.0e-6, k_m: 1.0e-7, w_min: 900.0, w_max: 800.0}\n'
     '    command_limit: [1.0, 1.0, 0.1]\n', 'rotor.w_max'),
    ('/**:\n  ros__parameters:\n    plant: rigid_body\n    sample_period: 0.01\n'
     '    model: {arm_length: 0.1, ixx: 0.01, iyy: 0.01, izz: 0.02, motor_time_constant: -0.02}\n'
     '    airframe: {mass: 0.5}\n'
     '    rotor: {k_f: 5.0e-6, k_m: 1.0e-7, w_min: 0.0, w_max: 1500.0}\n'
     '    command_limit: [1.0, 1.0, 0.1]\n', 'model.motor_time_constant'),
    ('/**:\n  ros__parameters:\n    plant: rigid_body\n    sample_period: 0.01\n'
     '    model: {arm_length: 0.1, ixx: 0.01, iyy: 0.01, izz: 0.02, motor_time_constant: 0.02}\n'
     '    command_limit: [1.0, 1.0, 0.1]\n', 'missing airframe.mass, rotor.k_f'),
    ('model: {ixx: 0.01}\n', 'ros__parameters'),
])
def test_a_bad_airframe_file_fails_at_load_with_the_field_named(tmp_path, text, match):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(DtdoError, match=match):
        sc.load_airframe(str(path))


@pytest.mark.parametrize('name', LAGGING)
def test_each_airframe_flies_the_fault_scenario_offline_with_matched_and_wrong_lag(name):
    tau = sc.load_airframe(name)['model.motor_time_constant']
    figures = {}
    for ratio in (1.0, 0.5, 2.0):  # model time constant / plant time constant
        s = sc.load('airframe', {'model.motor_time_constant': tau * ratio,
                                 'rotor.time_constant_scale': 1.0 / ratio}, name)
        figures[ratio] = _post_rms(simulate(s))
    assert np.all(figures[1.0][:2] <= 1e-3) and figures[1.0][2] <= 2e-3, figures
    # Stable with the model's motor constant half or twice the plant's. The goal is
    # within 3x of the matched figure; with gains: auto, from 6 s on: crazyflie 0.6-0.7x at
    # half, 1.7x at twice; hummingbird 1.0x both; px4_sih 1.1-5.9x at half (roll 0.18 mrad
    # against a matched 0.03) and 1.6-3.7x at twice. Within 3x or 0.2 mrad.
    for ratio in (0.5, 2.0):
        assert np.all(figures[ratio] <= np.maximum(3.0 * figures[1.0], 2e-4)), figures


@pytest.mark.parametrize('name', ['crazyflie', 'px4_sih'])
def test_without_the_lag_model_the_lagging_airframes_are_lost(name):
    tau = sc.load_airframe(name)['model.motor_time_constant']
    s = sc.load('airframe', {'model.motor_time_constant': 1e-6 * tau,
                             'rotor.time_constant_scale': 1e6}, name)
    flight = simulate(s)
    assert flight.diverged or np.max(_post_rms(flight)) > 1e-2


@pytest.mark.parametrize('name', LAGGING)
def test_dtdo_beats_a_px4_structured_pid_five_times_on_the_same_plant(name):
    s = sc.load('airframe', {}, name)
    limit = np.asarray(s.gains.command_limit)
    pid = ScalarAdapter(BatchPid(s.model, command_limit=limit,
                                 integrator_limit=0.3 * limit * np.asarray(s.model.beta)),
                        s.model, s.gains.command_limit)
    dtdo, base = _post_rms(simulate(s)), _post_rms(simulate(s, pid))
    assert np.all(base >= 5.0 * dtdo), (dtdo, base)
