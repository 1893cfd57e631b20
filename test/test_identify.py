"""``dtdo identify`` and ``dtdo tune`` on a bag recorded over DDS, as a user runs them."""

import functools
import json
import os
import random
import subprocess

import numpy as np
import pytest

from dtdo_attitude.bench.identify import airframe_yaml, ros_args
from dtdo_attitude.params.scenario import load_airframe
from dtdo_attitude.ros.ros_bench import record_flight

TRUTH = {'ixx': 0.00584, 'iyy': 0.00589, 'izz': 0.01125, 'motor_time_constant': 0.04}
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DTDO = os.path.join(ROOT, '.venv', 'bin', 'dtdo')


def _record(folder):
    """Fly the vehicle over DDS with the excitation on: an Imu at 250 Hz, 1 mrad noise."""
    vehicle = folder / 'vehicle.yaml'
    vehicle.write_text(airframe_yaml())
    out = str(folder / 'bag')
    codes = record_flight(170 + random.randrange(20), out, *ros_args(str(vehicle)))
    assert codes == [0, 0, 0, 0]
    return out


def _run(*args):
    return subprocess.run([DTDO, *args], capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_identify_and_tune_read_the_vehicle_from_a_recorded_flight(tmp_path):
    bag = _record(tmp_path)
    airframe = tmp_path / 'identified.yaml'
    out = _run('identify', bag, '--json', '-', '--out-airframe', str(airframe))
    assert out.returncode == 0, out.stderr
    est = json.loads(out.stdout)
    # Over DDS on a shared machine: the plant's applied_torque times each command from the
    # instant it acted, and the controller's parameters come from all its declarations.
    # Five flights (two beside a busy process) put every inertia within 1.4% and the motor
    # lag within 0.5%; held to the 5% and 10%.
    for key in ('ixx', 'iyy', 'izz'):
        assert est[key] == pytest.approx(TRUTH[key], rel=0.05), est
        lo, hi = est[f'{key}_ci']
        assert lo < est[key] < hi
    assert est['motor_time_constant'] == pytest.approx(0.04, rel=0.10), est
    assert 0.5e-3 < est['input_delay'] < 10e-3 and est['command_time'] == 'applied'
    assert est['actuator'].startswith('rotors')
    # The airframe file: physics only, what the node reads.
    values = load_airframe(str(airframe))
    assert values['model.ixx'] == pytest.approx(est['ixx'], rel=1e-5)
    assert values['model.input_delay'] == pytest.approx(est['input_delay'], rel=1e-5)
    assert values['rotor.k_f'] == 5.57e-06
    _tune(bag, tmp_path / 'tuned.yaml')


def _tune(bag, tuned):
    """``dtdo tune`` designs, checks and writes gains that are stable on the true vehicle."""
    from dtdo_attitude.analysis.stability import analyze
    from dtdo_attitude.params.nodes import controller_defaults
    from dtdo_attitude.params.scenario import build_core

    out = _run('tune', bag, '--out', str(tuned))
    assert out.returncode == 0, out.stdout + out.stderr
    assert 'check: passed' in out.stdout and 'airframe written' in out.stdout
    text = tuned.read_text()
    assert '# check: passed' in text and 'gains: auto' in text
    values = {**controller_defaults(), **load_airframe(str(tuned))}
    model, gains = build_core(values)
    scale = TRUTH['ixx'] / values['model.ixx']
    report = analyze(model, gains, 'zoh', 0.0, scale, TRUTH['motor_time_constant'])
    assert report.spectral_radius < 1.0


def test_a_flight_flown_without_excitation_is_refused_in_one_line_with_each_reason():
    # The paper demo's bag: an erf and a fault, no test signal.
    fixture = os.path.join(os.path.dirname(__file__), 'fixtures', 'demo_bag')
    out = _run('identify', fixture)
    assert out.returncode == 2
    assert out.stderr.startswith('dtdo: error: ') and 'Traceback' not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert all(f'{axis}: ' in out.stderr for axis in ('roll', 'pitch', 'yaw'))
    assert 'fly with sysid.amplitude > 0' in out.stderr


def test_the_identification_figures_are_rendered_from_their_results():
    from dtdo_attitude.bench.identify import readme_table, render

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, 'benchmarks', 'identify.json'), encoding='utf-8') as fh:
        results = json.load(fh)
    with open(os.path.join(root, 'docs', 'identify.md'), encoding='utf-8') as fh:
        assert fh.read() == render(results)
    with open(os.path.join(root, 'README.md'), encoding='utf-8') as fh:
        assert readme_table(results) in fh.read()
    # What the README claims of the rotor model offline: within the bounds.
    for key, e in results['summary'].items():
        if key.endswith('/rotors'):
            assert max(e[f'{k}_error'] for k in ('ixx', 'iyy', 'izz')) < 0.05, key
            assert e['motor_time_constant_error'] < 0.10 and e['input_delay_error'] < 2e-3


def test_the_rotorpy_section_names_the_axes_whose_damping_was_held_at_zero():
    from dtdo_attitude.bench.identify import render

    with open(os.path.join(ROOT, 'benchmarks', 'identify.json'), encoding='utf-8') as fh:
        results = json.load(fh)
    assert 'Held at 0' not in render(results)  # the run on record: all three positive
    d = results['rotorpy']['with_damping']
    d['damping']['pitch'], d['damping_at_zero'] = 0.0, ['pitch']
    text = render(results)
    assert 'pitch 0,' in text and 'Held at 0 on pitch: the free fit went negative' in text


@pytest.mark.slow
def test_the_tuned_file_flies_the_true_vehicle_within_one_and_a_half_of_its_true_physics(
        tmp_path):
    # The recorded flight's tune, flown offline on the true vehicle through the live tick in
    # the airframe scenario (0.2 rad waves, a 10% moment fault at 5 s), Imu at 250 Hz, the
    # torque acting 2.5 ms after its tick (the transport measured over DDS), against the
    # airframe file of the true physics: post-fault RMS from the plant's truth.
    from dtdo_attitude.bags.identify import airframe_text
    from dtdo_attitude.bench.identify import identify_bag, tune
    from dtdo_attitude.bench.liveloop import fly
    from dtdo_attitude.params.nodes import controller_defaults
    from dtdo_attitude.params.scenario import build_core, load
    from dtdo_attitude.sim.sensor import TimingSpec

    fixture = os.path.join(os.path.dirname(__file__), 'fixtures', 'sysid_bag')
    res, flight = identify_bag(fixture)
    check = tune(res, flight)
    assert check.passed, check.reason
    tuned, truth = tmp_path / 'tuned.yaml', tmp_path / 'truth.yaml'
    tuned.write_text(airframe_text(res, flight.values, fixture, check))
    truth.write_text(airframe_yaml())
    node = {'design.imu_rate': 250.0, 'model.input_delay': 0.003}  # the node's default link
    s = load('airframe', node, str(truth))
    model, gains = build_core({**controller_defaults(), **load_airframe(str(tuned)),
                               'design.imu_rate': 250.0})
    timing = TimingSpec(rate=250.0)
    true_run = fly(s, timing, transport=0.0025)
    tuned_run = fly(s, timing, transport=0.0025,
                    controller=lambda loop: loop.request(model, gains))
    a, b = (r.rms_after(s.fault_time + 1.0) for r in (true_run, tuned_run))
    assert np.all(np.isfinite(a)) and np.all(b <= 1.5 * a), (a, b)


def test_the_plant_s_applied_torque_times_each_command_from_when_it_acted():
    # Commands sent every 10 ms; the plant applied them 2-30 ms later (its executor's turn,
    # uneven): the fit reads the applied instants, and the transport is their median lag.
    from dtdo_attitude.bags.identify import _applied_times
    from dtdo_attitude.bags.mcap_io import TopicData

    sent = np.arange(20, dtype=np.int64) * 10_000_000
    lag = np.array([2, 3, 30, 2, 4] * 4, dtype=np.int64) * 1_000_000
    torque = TopicData('geometry_msgs/msg/WrenchStamped', sent + 1_000_000, sent,
                       np.zeros((20, 3)))
    applied = TopicData('geometry_msgs/msg/WrenchStamped', sent + lag, sent + lag,
                        np.zeros((20, 3)))
    t, transport, clock = _applied_times(torque, applied, lambda ns: np.asarray(ns) * 1e-9)
    assert clock == 'applied'
    np.testing.assert_allclose(t, (sent + lag) * 1e-9, rtol=0, atol=1e-12)
    # Each against the newest command sent before it (the 30 ms one: 0 ms after the
    # third command after its own), so one late command cannot drag the median.
    assert transport == pytest.approx(2e-3, abs=1e-9)


@pytest.mark.slow
def test_rotorpys_crazyflie_is_identified_and_tuned_from_a_bag_recorded_over_dds(tmp_path):
    # Someone else's physics behind the topics: quad_plant_sim steps RotorPy's own crazyflie
    # (rotor drag included); the controller flies the crazyflie's file with the excitation.
    # In lockstep on the plant's clock: in real time, a loaded machine held the controller
    # 30-48 ms now and then and the crazyflie swung past recovery's 10 rad/s in the pitch
    # excitation (this test's CI failure; `dtdo bench identify` flies it in real time).
    # Four lockstep flights put each inertia 1.4-4.4% above RotorPy's quad_params and the
    # motor time constant 2.1-3.3% below (held to the 5% and 10%); --damping 0.9-2.4%
    # off. Three more beside a CPU hog: inertia +2.2-3.0%, tau -2.8 to -3.2%, --damping -0.6
    # to +2.4%, the tuned file's RMS 0.66x the own file's.
    from dtdo_attitude.bench.identify import rotorpy_check, rotorpy_truth

    vehicle = os.path.join(ROOT, 'config', 'airframes', 'crazyflie.yaml')
    # dtdo bench identify's own sequence, on the plant's clock
    r = rotorpy_check(str(tmp_path), vehicle,
                      functools.partial(record_flight, 200 + random.randrange(20)),
                      lockstep=True)
    assert r.exit_codes == [0, 0, 0, 0]
    truth = rotorpy_truth()
    for res in (r.plain, r.damped):  # --damping too: a rate damping per axis
        est = res.as_json()
        for key in ('ixx', 'iyy', 'izz'):
            assert est[key] == pytest.approx(truth[key], rel=0.05), est
        assert est['motor_time_constant'] == pytest.approx(truth['motor_time_constant'],
                                                           rel=0.10), est
    assert r.check.passed, r.check.reason
    assert os.path.getsize(r.tuned_file) > 0
    own, mine = r.own_rms, r.tuned_rms
    assert np.all(np.isfinite(own)) and np.all(mine <= 1.5 * own), (own, mine)


def test_identify_with_damping_reports_a_damping_per_identified_axis():
    # The recorded DDS flight of our own rigid body (no aerodynamics): with --damping each
    # axis gets a damping figure, never negative. Here the free fit would make every
    # axis' damping negative (the bag's timing and noise, no air): each is held at 0 and
    # is the fit without it (its inertia and interval within 1e-4: the (tau, delay)
    # search takes a slightly different path), and the output says so.
    bag = os.path.join(ROOT, 'test', 'fixtures', 'sysid_bag')
    plain = _run('identify', bag, '--json', '-')
    damped = _run('identify', bag, '--damping', '--json', '-')
    text = _run('identify', bag, '--damping')
    assert plain.returncode == damped.returncode == text.returncode == 0, damped.stderr
    a, b = json.loads(plain.stdout), json.loads(damped.stdout)
    assert all(v is None for v in a['damping'].values())
    assert all(b['damping'][axis] >= 0.0 for axis in ('roll', 'pitch', 'yaw')), b['damping']
    assert b['damping_at_zero'] == ['roll', 'pitch', 'yaw']
    assert 'damping held at 0 on roll, pitch, yaw' in text.stdout
    for key in ('ixx', 'iyy', 'izz'):
        assert b[key] == pytest.approx(TRUTH[key], rel=0.15), b
        assert b[key] == pytest.approx(a[key], rel=1e-4)
        assert b[f'{key}_ci'] == pytest.approx(a[f'{key}_ci'], rel=1e-4)
