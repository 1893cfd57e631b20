"""
Identification and tuning from bags, and ``dtdo bench identify``: how close, and how honest.

:func:`identify_bag` and :func:`tune` are ``dtdo identify`` and ``dtdo tune``: the
bag's flight (:mod:`dtdo_attitude.bags.identify`) through
:func:`~dtdo_attitude.analysis.sysid.identify`, with the airframe's rotors where the
bag's controller knew them, then the design and its check, which flies the
recorded reference through the identified vehicle (the live tick offline).

The benchmark:

A vehicle in no shipped file (:data:`VEHICLE`: 0.5 kg, 1.6x the hummingbird's
inertia, 40 ms motors) flies 26 s through the live tick with the excitation on
(0.2 of each axis' command limit, 8 s per axis), 1 mrad / 1 mrad/s of Imu noise,
its commands acting 4.3 ms after their tick. Per Imu rate and seed,
:func:`~dtdo_attitude.analysis.sysid.identify` runs with the rotor model and with
the torque lag alone; the table gives the worst error over the seeds and how
often each truth fell inside its 95% interval (with Wilson intervals). One flight
over DDS (each node its own process, the recorder writing the bag, ``dtdo
identify`` reading it) adds the figures of a real-time run.
"""

import math
import os
import shutil
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from . import wilson, write_figures
from ..analysis.sysid import LinearActuator, RotorActuator, identify
from ..bags.identify import TuneCheck, physics, read_flight, with_transport
from ..core.euler import wrapped
from ..core.exceptions import IdentificationError

VEHICLE = {'sample_period': 0.01, 'plant': 'rigid_body', 'model.arm_length': 0.17,
           'model.ixx': 0.00584, 'model.iyy': 0.00589, 'model.izz': 0.01125,
           'model.motor_time_constant': 0.04, 'airframe.mass': 0.5, 'airframe.geometry': 'x',
           'rotor.k_f': 5.57e-06, 'rotor.k_m': 1.36e-07, 'rotor.w_min': 0.0,
           'rotor.w_max': 1500.0}
TRUTH = {'ixx': 0.00584, 'iyy': 0.00589, 'izz': 0.01125, 'motor_time_constant': 0.04,
         'input_delay': 0.0043}
# Tick phase 3.7 ms + 4.3 ms lands on a 1 ms physics step: the true delay is exactly that.
TRANSPORT = 0.0043
# The controller's model 40% under in inertia and its motors thought twice as slow.
MODEL_OFF = {'model.ixx': 0.6 * 0.00584, 'model.iyy': 0.6 * 0.00589, 'model.izz': 0.6 * 0.01125,
             'model.motor_time_constant': 0.08, 'plant.inertia_scale': 1.0 / 0.6,
             'rotor.time_constant_scale': 0.5}
RATES = (100.0, 1000.0)
KEYS = ('ixx', 'iyy', 'izz', 'motor_time_constant', 'input_delay')


def flight(rate, seed=0, model=None, duration=26.0, noise=1e-3, amplitude=0.2):
    """Fly :data:`VEHICLE` with the excitation on; return ``(LiveResult, RotorActuator)``."""
    from ..core.excitation import ExcitationSpec
    from ..live.control_loop import LoopOptions
    from ..params.scenario import from_values, load_values
    from ..sim import build
    from ..sim.sensor import TimingSpec
    from .liveloop import fly

    values = load_values('airframe')
    values.update(VEHICLE)
    values.update({'fault.type': 'none', 'duration': duration, 'noise.angle_std': noise,
                   'noise.rate_std': noise, 'seed': seed,
                   'reference.amplitude': [0.0, 0.0, 0.0]})
    values.update(model or {})  # the controller's model; the plant's scales keep the truth
    s = from_values(values, 'identify')
    options = LoopOptions(sysid=ExcitationSpec(amplitude=amplitude, duration=8.0))
    res = fly(s, TimingSpec(rate=rate), options, seed=seed, transport=TRANSPORT)
    return res, RotorActuator(build.plant(s))


def _row(result):
    if result is None:
        return {k: None for k in KEYS} | {f'{k}_ci': None for k in KEYS} | {
            'residual_rms': None}
    out = result.as_json()
    return {k: out[k] for k in KEYS} | {f'{k}_ci': out[f'{k}_ci'] for k in KEYS} | {
        'residual_rms': out['residual_rms']}


def _one(args):
    from ..analysis.sysid import LinearActuator, identify

    from ..core.exceptions import IdentificationError

    rate, seed, model = args
    res, rotors = flight(rate, seed, MODEL_OFF if model else None)
    data = (res.imu_t, res.imu_w, res.t, res.torque, (res.t, res.excitation))
    error = float(np.max(np.abs(res.error[res.t > 1.0])))

    def attempt(actuator):
        try:
            return identify(*data, actuator=actuator)
        except IdentificationError:
            return None
    return {'rate': rate, 'seed': seed, 'model_off': bool(model), 'tracking_max': error,
            'rotors': _row(attempt(rotors)), 'torque_lag': _row(attempt(LinearActuator()))}


def summarize(rows):
    """Per case (rate, model) and model: worst relative error and coverage of each truth."""
    out = {}
    cases = sorted({(r['rate'], r['model_off']) for r in rows})
    for rate, off in cases:
        sel = [r for r in rows if r['rate'] == rate and r['model_off'] == off]
        for model in ('rotors', 'torque_lag'):
            entry = {'runs': len(sel), 'tracking_max': max(r['tracking_max'] for r in sel)}
            for k in KEYS:
                est = np.array([math.inf if r[model][k] is None else r[model][k]
                                for r in sel], float)  # not identified: an infinite error
                if k == 'input_delay':
                    entry[f'{k}_error'] = float(np.max(np.abs(est - TRUTH[k])))
                else:
                    entry[f'{k}_error'] = float(np.max(np.abs(est / TRUTH[k] - 1.0)))
                inside = sum(1 for r in sel if r[model][f'{k}_ci'] and
                             r[model][f'{k}_ci'][0] <= TRUTH[k] <= r[model][f'{k}_ci'][1])
                entry[f'{k}_coverage'] = inside / len(sel)
                entry[f'{k}_coverage_ci'] = list(wilson(inside, len(sel)))
            out[f'{rate:g}/{"model_off" if off else "model_true"}/{model}'] = entry
    return out


def ros_args(vehicle):
    """
    Return (plant args, controller args) of the DDS flight, its airframe file ``vehicle``.

    The excitation's abort bound is 0.5 rad, not 0.2: the Python plant on two shared
    cores now and then takes its commands 40-200 ms late (its ``applied_torque`` shows
    it), a kick no vehicle's autopilot gives, which swung the vehicle 0.2 rad and ended
    the excitation before yaw in two flights of five. The fit times each command by
    when it acted, so the late ones do not bias it.
    """
    return (('--params-file', vehicle, '-p', 'noise.angle_std:=0.001', '-p',
             'noise.rate_std:=0.001', '-p', 'disturbance.enabled:=false', '-p',
             'imu_rate:=250.0'),
            ('--params-file', vehicle, '-p', 'sysid.amplitude:=0.2', '-p',
             'sysid.duration:=6.0', '-p', 'design.imu_rate:=250.0', '-p',
             'sysid.abort_error:=0.5'))


def airframe_yaml():
    """Return :data:`VEHICLE` as an airframe file."""
    v = VEHICLE
    return ('/**:\n  ros__parameters:\n'
            f'    sample_period: {v["sample_period"]}\n    plant: rigid_body\n'
            f'    model: {{arm_length: {v["model.arm_length"]}, ixx: {v["model.ixx"]}, '
            f'iyy: {v["model.iyy"]}, izz: {v["model.izz"]}, '
            f'motor_time_constant: {v["model.motor_time_constant"]}}}\n'
            f'    airframe: {{mass: {v["airframe.mass"]}, geometry: x}}\n'
            f'    rotor: {{k_f: {v["rotor.k_f"]}, k_m: {v["rotor.k_m"]}, w_min: 0.0, '
            f'w_max: {v["rotor.w_max"]}, directions: [1.0, -1.0, 1.0, -1.0]}}\n')


ROTORPY_VEHICLE = 'crazyflie'  # RotorPy's own parameter set, rotor drag included


def rotorpy_truth():
    """Return RotorPy's crazyflie as ``dtdo identify`` keys (its ``quad_params``)."""
    from ..sim.rotorpy_plant import rotorpy_params

    p = rotorpy_params(None, ROTORPY_VEHICLE)
    return {'ixx': float(p['Ixx']), 'iyy': float(p['Iyy']), 'izz': float(p['Izz']),
            'motor_time_constant': float(p['tau_m'])}


def rotorpy_ros_args(vehicle_file, rate=250.0, lockstep=False):
    """
    Return (plant args, controller args): RotorPy's crazyflie behind the topics.

    ``quad_plant_sim`` steps RotorPy's own equations (rotor drag included) in 4 ms RK4
    steps woken at 250 Hz in real time (its derivative costs 0.35-0.45 ms a call: no
    1 kHz real-time plant), each command acting from the step boundary its
    ``applied_torque`` gives. The controller flies ``vehicle_file`` (the crazyflie's
    physics) with the excitation. ``lockstep``: the plant is the time source
    (``publish_clock``, the others on ``use_sim_time``) in 2 ms steps, each 10 ms
    period waiting up to 10 s for its command; for a machine whose load starves the
    real-time flight (two busy cores held the controller 30-48 ms, and the crazyflie,
    at 100 Hz, swung past recovery's 10 rad/s in the pitch excitation).
    """
    plant, controller = ros_args(vehicle_file)
    step = ('-p', 'integration_step:=0.002', '-p', 'physics_rate:=500.0', '-p',
            'lockstep_timeout:=10.0') if lockstep else \
        ('-p', 'integration_step:=0.004', '-p', 'physics_rate:=250.0')
    plant = (*plant, '-p', 'plant:=rotorpy', '-p', f'rotorpy.vehicle:={ROTORPY_VEHICLE}',
             *step, '-p', f'imu_rate:={rate}')
    return plant, (*controller, '-p', f'design.imu_rate:={rate}')


def fly_on_rotorpy(airframe_file, tuned_file=None, rate=250.0, transport=0.004):
    """
    Fly RotorPy's crazyflie in the airframe scenario; return the post-fault RMS (3,).

    The node's tick (``bench/liveloop.py``) with ``airframe_file``'s gains, or with
    those ``tuned_file`` designs; errors from RotorPy's truth, 1 s after the fault.
    """
    from ..params.nodes import controller_defaults
    from ..params.scenario import build_core, load, load_airframe
    from ..sim.sensor import TimingSpec
    from .liveloop import fly

    s = load('airframe', {'plant': 'rotorpy', 'rotorpy.vehicle': ROTORPY_VEHICLE,
                          'design.imu_rate': rate, 'integration_step': 0.001}, airframe_file)
    tuned = None if tuned_file is None else build_core(
        {**controller_defaults(), **load_airframe(tuned_file), 'design.imu_rate': rate})

    def request(loop):  # the tuned design, asked for as the node does on a parameter change
        loop.request(*tuned)
    run_ = fly(s, TimingSpec(rate=rate), transport=transport,
               controller=None if tuned is None else request)
    return run_.rms_after(s.fault_time + 1.0)


@dataclass(frozen=True)
class RotorpyCheck:
    """
    What :func:`rotorpy_check` found.

    Attributes
    ----------
    exit_codes : list of int
        The flight's processes (plant, controller, reference, recorder).
    plain, damped : Identification
        ``dtdo identify`` of the bag, without and with ``--damping``.
    flight : Flight
        The bag's flight as the identification read it.
    check : TuneCheck
        ``dtdo tune``'s check of the plain identification.
    tuned_file : str or None
        The tuned airframe file, written when the check passed.
    own_rms, tuned_rms : ndarray or None
        Post-fault RMS (3,) on RotorPy of the vehicle's own file and of the tuned one.

    """

    exit_codes: list
    plain: object
    damped: object
    flight: object
    check: TuneCheck
    tuned_file: str = None
    own_rms: np.ndarray = None
    tuned_rms: np.ndarray = None


def rotorpy_check(folder, vehicle_file, record, lockstep=False):
    """
    Identify RotorPy's crazyflie over DDS, tune from the bag, fly the tune on RotorPy.

    ``record(bag, plant_args, controller_args, sim_time=lockstep)`` records
    ``folder/bag`` over DDS and returns the processes' exit codes
    (``ros.ros_bench.record_flight`` with a domain: the bench layer does not import
    ROS). The flight is :func:`rotorpy_ros_args`'s, in real time or (``lockstep``) on
    the plant's clock; the bag is identified with and without the damping, the tune checked, and
    when it passes ``folder/tuned.yaml`` is written and it and ``vehicle_file`` flown on
    RotorPy (:func:`fly_on_rotorpy`): ``dtdo bench identify`` and its test, one sequence.
    """
    from ..bags.identify import airframe_text

    bag = os.path.join(folder, 'bag')
    shutil.rmtree(bag, ignore_errors=True)
    os.makedirs(folder, exist_ok=True)
    codes = record(bag, *rotorpy_ros_args(vehicle_file, lockstep=lockstep), sim_time=lockstep)
    plain, flight = identify_bag(bag)
    damped = identify_bag(bag, damping=True)[0]
    check = tune(plain, flight)
    if not check.passed:
        return RotorpyCheck(codes, plain, damped, flight, check)
    tuned = os.path.join(folder, 'tuned.yaml')
    with open(tuned, 'w', encoding='utf-8') as fh:
        fh.write(airframe_text(plain, flight.values, bag, check))
    return RotorpyCheck(codes, plain, damped, flight, check, tuned,
                        fly_on_rotorpy(vehicle_file), fly_on_rotorpy(vehicle_file, tuned))


def run(seeds=20, workers=2, ros=None, rotorpy=None):
    """Fly every case; return the results (rows, summary; ``ros``, ``rotorpy``: DDS flights)."""
    jobs = [(rate, seed, False) for rate in RATES for seed in range(seeds)]
    jobs += [(250.0, seed, True) for seed in range(max(1, seeds // 4))]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        rows = list(pool.map(_one, jobs))
    out = {'truth': TRUTH, 'rows': rows, 'summary': summarize(rows), 'seeds': seeds}
    if ros:
        out['ros'] = ros
    if rotorpy:
        out['rotorpy'] = {**rotorpy, 'truth': rotorpy_truth()}
    return out


def _pct(v):
    return f'{100 * v:.1f}%'


def render(results, command='dtdo bench identify'):
    """Return docs/identify.md."""
    s = results['summary']
    lines = ['# Identification: how close, and how honest', '',
             f'Generated by `{command}`; do not edit by hand.', '',
             'The vehicle is in no shipped file: 0.5 kg, 1.6x the hummingbird\'s inertia '
             '(ixx 0.00584, iyy 0.00589, izz 0.01125 kg m^2), 40 ms motors. It flies 26 s '
             'through the live tick (`bench/liveloop.py`) with `sysid.amplitude` 0.2 (8 s per '
             'axis, bits of the motor time constant), Imu noise 1 mrad and 1 mrad/s, its '
             'commands acting 4.3 ms after their tick. Errors are the worst over the seeds; '
             'coverage is how often the truth fell inside the 95% interval (Wilson interval '
             'beside it).', '',
             '| Imu, controller model | actuator model | runs | tracking max (rad) | '
             'inertia error | motor lag error | delay error (ms) | inertia coverage | '
             'lag coverage | delay coverage |', '|' + '---|' * 10]
    for key, e in s.items():
        rate, model, act = key.split('/')
        cov_j = min(e[f'{k}_coverage'] for k in ('ixx', 'iyy', 'izz'))
        lo, hi = (min(e[f'{k}_coverage_ci'][0] for k in ('ixx', 'iyy', 'izz')),
                  min(e[f'{k}_coverage_ci'][1] for k in ('ixx', 'iyy', 'izz')))
        err_j = max(e[f'{k}_error'] for k in ('ixx', 'iyy', 'izz'))
        lines.append(
            f'| {rate} Hz, {"40% / 2x off" if model == "model_off" else "true"} | '
            f'{"rotors" if act == "rotors" else "torque lag"} | {e["runs"]} | '
            f'{e["tracking_max"]:.3f} | {_pct(err_j)} | '
            f'{_pct(e["motor_time_constant_error"])} | {1e3 * e["input_delay_error"]:.3f} | '
            f'{_pct(cov_j)} [{_pct(lo)}, {_pct(hi)}] | '
            f'{_pct(e["motor_time_constant_coverage"])} | {_pct(e["input_delay_coverage"])} |')
    lines += ['', 'Inertia coverage is the worst axis. "Rotors" is the model `dtdo identify` '
              'uses when the bag\'s controller knew its airframe\'s rotors (the mixer, '
              'thrust k_f w^2, each rotor speed lagging); "torque lag" a lag of the torque '
              'alone, what is left for a vehicle of unknown rotors. 1 mrad of attitude noise '
              'makes the yaw command chatter into its limit, the rotors then leave the '
              'small-signal regime, and the torque lag is biased beyond its intervals.']
    ros = results.get('ros')
    if ros:
        t = results['truth']
        lines += ['', '## Over DDS', '',
                  'The same vehicle in real time: `quad_plant_sim` (Imu 250 Hz, 1 mrad '
                  'noise), `controller` (`sysid.amplitude:=0.2`, 6 s per axis), `reference` '
                  'and `recorder`, each its own process on two cores; `dtdo identify` on the '
                  'bag. ' + _timed_by(ros) + ': their transport from the tick was '
                  f'{1e3 * ros.get("transport_median", 0):.2f} ms (median).', '',
                  '| quantity | truth | identified | 95% interval |',
                  '|---|---|---|---|']
        for k in ('ixx', 'iyy', 'izz', 'motor_time_constant', 'input_delay'):
            ci = ros.get(f'{k}_ci')
            truth = t[k] if k != 'input_delay' else None
            lines.append(f'| {k} | {"" if truth is None else f"{truth:.5g}"} | '
                         f'{"n/a" if ros.get(k) is None else f"{ros[k]:.5g}"} | '
                         f'{"n/a" if ci is None else f"[{ci[0]:.5g}, {ci[1]:.5g}]"} |')
        lines += ['', 'The delay over DDS has no truth to compare with: it is what the '
                  'controller should be designed for (`model.input_delay`).']
    if results.get('rotorpy'):
        lines += _render_rotorpy(results['rotorpy'])
    return '\n'.join(lines) + '\n'


def _render_rotorpy(r):
    """Return the lines of the section on RotorPy's crazyflie behind the topics."""
    t = r['truth']
    lines = ['', f'## Someone else\'s physics: RotorPy\'s {ROTORPY_VEHICLE} behind the topics', '',
             f'`quad_plant_sim` with `plant: rotorpy`, `rotorpy.vehicle: {ROTORPY_VEHICLE}` '
             '(RotorPy 3.0.0\'s own equations, rotor drag included, 4 ms RK4 steps at 250 Hz '
             'in real time, Imu 250 Hz, 1 mrad noise); the controller flies '
             '`config/airframes/crazyflie.yaml` with `sysid.amplitude:=0.2`; `dtdo identify` '
             'on the bag, against RotorPy\'s `crazyflie_params`, and `dtdo identify '
             '--damping` (a rate damping per axis fitted too).', '',
             '| quantity | RotorPy | identified | 95% interval | error | with --damping | '
             'its interval |', '|---|---|---|---|---|---|---|']
    d = r.get('with_damping') or {}
    for k in ('ixx', 'iyy', 'izz', 'motor_time_constant'):
        row = [k, f'{t[k]:.5g}']
        for est in (r, d):
            v, ci = est.get(k), est.get(f'{k}_ci')
            if v is None:
                row += ['not identified', '', ''] if est is r else ['not identified', '']
                continue
            holds = 'holds' if ci[0] <= t[k] <= ci[1] else 'misses'
            cell = f'[{ci[0]:.5g}, {ci[1]:.5g}] ({holds} the truth)'
            row += [f'{v:.5g}', cell, _pct(v / t[k] - 1.0)] if est is r else \
                [f'{v:.5g} ({_pct(v / t[k] - 1.0)})', cell]
        lines.append('| ' + ' | '.join(row) + ' |')
    damping = d.get('damping') or {}
    lines += ['', 'Damping fitted with `--damping` (N m s/rad; RotorPy\'s rotor drag gives about '
              '5e-6 on roll and pitch and 1.4e-5 on yaw at hover, from its k_z, k_d and arm): '
              + ', '.join(f'{a} {v:.3g}' for a, v in damping.items() if v is not None) + '.']
    if d.get('damping_at_zero'):
        lines[-1] += (f' Held at 0 on {", ".join(d["damping_at_zero"])}: the free fit went '
                      'negative there, which is not the air.')
    if r.get('tune_passed'):
        a, b = r['true_file_rms'], r['tuned_file_rms']
        ratio = max(bb / aa for aa, bb in zip(a, b))
        lines += ['', '`dtdo tune` on the same bag: check passed. Its file and the crazyflie\'s '
                  'own, each flown on RotorPy\'s crazyflie through the node\'s tick in the '
                  'airframe scenario (10% moment fault), post-fault RMS roll / pitch / yaw '
                  f'(rad) from RotorPy\'s truth: own file {a[0]:.3g} / {a[1]:.3g} / {a[2]:.3g}, '
                  f'tuned file {b[0]:.3g} / {b[1]:.3g} / {b[2]:.3g}: {ratio:.2f}x at worst '
                  '(the goal: within 1.5x).']
    else:
        lines += ['', f'`dtdo tune` refused the bag: {r.get("tune_reason")}.']
    return lines


def _timed_by(ros):
    """Say what timed the commands of the DDS flight's fit."""
    if ros.get('command_time') == 'applied':
        return ('Each command is timed from the instant the plant began to fly it (its '
                '`quad_plant_sim/applied_torque`)')
    return 'Commands act when they arrive (the recorder\'s receive time)'


def readme_table(results):
    """Return the README's short table: the rotor model, per Imu rate and model."""
    lines = ['| Imu, controller model | inertia error | motor lag error | delay error | '
             'truth inside its 95% interval |', '|---|---|---|---|---|']
    for key, e in results['summary'].items():
        rate, model, act = key.split('/')
        if act != 'rotors':
            continue
        err_j = max(e[f'{k}_error'] for k in ('ixx', 'iyy', 'izz'))
        cov = min(e[f'{k}_coverage'] for k in KEYS)
        lines.append(f'| {rate} Hz, {"40% / 2x off" if model == "model_off" else "true"} | '
                     f'{_pct(err_j)} | {_pct(e["motor_time_constant_error"])} | '
                     f'{1e3 * e["input_delay_error"]:.2f} ms | {_pct(cov)} of {e["runs"]} |')
    return '\n'.join(lines)


def regenerate(root, seeds=20, workers=2, ros=None, rotorpy=None):
    """Run the benchmark and write benchmarks/identify.json and docs/identify.md."""
    results = run(seeds, workers, ros, rotorpy)
    write_figures(root, 'identify', results, render(results))
    return results


def actuator_of(values):
    """
    Return how the bag's commands become moments: its rotors where the controller knew them.

    A controller flown with an airframe's rotors (``rotor.k_f`` > 0: mass, geometry, arm,
    ``k_f``, ``k_m`` and speed limits) gives a :class:`RotorActuator` with its mixer;
    else the torque itself lags (:class:`LinearActuator`).
    """
    if values.get('rotor.k_f', 0.0) <= 0.0:
        return LinearActuator()
    from ..params.scenario import from_values, load_values
    from ..sim import build

    base = load_values('airframe')
    base.update({k: v for k, v in values.items() if k in base or '.' in k})
    base.update({'plant': 'rigid_body', 'fault.type': 'none', 'disturbance.enabled': False})
    return RotorActuator(build.plant(from_values(base, 'identify')))


def identify_bag(path, namespace='', damping=False):
    """Identify the vehicle of a bag; return ``(Identification, Flight)``."""
    flight = read_flight(path, namespace)
    actuator = actuator_of(flight.values)
    try:
        result = identify(flight.imu_t, flight.imu_w, flight.cmd_t, flight.cmd_u,
                          flight.excitation, actuator=actuator, damping=damping)
    except IdentificationError as exc:
        hint = '' if flight.excitation is not None else (
            ' (the bag has no dtdo_controller/sysid_excitation: fly with sysid.amplitude > 0)')
        raise IdentificationError(f'{path}: {exc}{hint}') from None
    result = with_transport(result, flight)
    result.extra['actuator'] = ('rotors (the airframe\'s mixer, thrust k_f w^2, each rotor '
                                'speed lagging)' if isinstance(actuator, RotorActuator)
                                else 'torque lag (no rotors known)')
    if flight.excitation is None:
        result.extra['note'] = ('no dtdo_controller/sysid_excitation in the bag: the whole '
                                'flight is fitted')
    return result, flight


def _corners(result, model):
    """Yield (inertia scale, motor time constant, unknown delay in T0) at the box's corners."""
    ratios = [result.inertia_ci[i] / result.inertia[i] for i in range(3) if result.identified[i]]
    low = min(r[0] for r in ratios)
    high = max(r[1] for r in ratios)
    extra = max(0.0, result.input_delay_ci[1] - result.input_delay) / model.sample_period
    for scale in (low, high):
        for tau in result.motor_time_constant_ci:
            for delay in (0.0, extra):
                yield float(scale), float(tau), float(delay)


def tune(result, flight):
    """Design gains from the identified physics and check them; return a :class:`TuneCheck`."""
    from ..analysis.stability import analyze, delay_margin
    from ..params.scenario import build_core

    values = {**physics(result, flight.values), 'gains': 'auto'}
    model, gains = build_core(values)
    corners = list(_corners(result, model))
    radius = max(analyze(model, gains, 'zoh', d, s, tau).spectral_radius
                 for s, tau, d in corners)
    margin = delay_margin(model, gains) * model.sample_period
    reason = ''
    if not radius < 1.0:
        reason = (f'the design is unstable somewhere in the identified intervals (spectral '
                  f'radius {radius:.4f} >= 1); fly a longer or larger excitation')
    predicted = replayed = recorded = None
    if flight.reference is not None and values.get('rotor.k_f', 0.0) > 0.0:
        predicted = _replay(values, flight, result)
        flown = flight.values  # its model and gains; the plant the identified one
        ids = [i for i in range(3) if result.identified[i]]
        keys = [('model.ixx', 'model.iyy', 'model.izz')[i] for i in ids]
        scale = float(np.mean([result.inertia[i] / flown[k] for i, k in zip(ids, keys)]))
        replayed = _replay({**flown, 'plant.inertia_scale': scale,
                            'rotor.time_constant_scale': result.motor_time_constant /
                            max(flown['model.motor_time_constant'], 1e-6)}, flight, result)
        recorded = _recorded_rms(flight)
        if not reason and not np.all(np.isfinite(predicted)):
            reason = 'the recorded flight, flown through the identified model, diverged'
        elif not reason and replayed is not None and np.all(np.isfinite(replayed)) and \
                np.max(predicted) > 2.0 * max(np.max(replayed), 1e-4):
            reason = (f'the new gains track the recorded reference worse than the flown ones '
                      f'(RMS {np.max(predicted):.3g} against {np.max(replayed):.3g} rad)')
    return TuneCheck(gains, float(radius), len(corners), float(margin), predicted, replayed,
                     recorded, not reason, reason)


class _Recorded:
    """The bag's reference, sampled as a reference trajectory (linear between samples)."""

    def __init__(self, t, values):
        self.t, self.v = t, values

    def sample(self, t):
        a = tuple(float(np.interp(t, self.t, self.v[:, j])) for j in range(3))
        return a, (0.0, 0.0, 0.0)


def _replay(values, flight, result):
    """
    Fly the recorded reference through a rigid body; return the true tracking RMS.

    ``values`` are the controller's (model and gains) with the plant's mismatch
    (``plant.inertia_scale``, ``rotor.time_constant_scale``); the Imu at the flight's
    rate, the torque acting the identified delay after its tick.
    """
    from ..live.control_loop import LoopOptions
    from ..params.scenario import from_values, load_values
    from ..sim.sensor import TimingSpec
    from .liveloop import fly

    base = load_values('airframe')
    base.update({k: v for k, v in values.items() if k in base or '.' in k})
    t_ref, ref = flight.reference
    t_end = float(min(t_ref[-1], flight.cmd_t[-1]))
    base.update({'plant': 'rigid_body', 'fault.type': 'none', 'duration': t_end,
                 'disturbance.enabled': False})
    scenario = from_values(base, 'replay')
    rate = max(1.0, min(1000.0, result.imu_rate))
    res = fly(scenario, TimingSpec(rate=rate), LoopOptions.from_values(flight.options),
              transport=result.input_delay, reference=_Recorded(t_ref, ref))
    if res.diverged:
        return np.full(3, math.inf)
    return res.rms_after(1.0)


def _recorded_rms(flight):
    """Return the bag's tracking RMS from 1 s on: the plant's truth if recorded, else the error."""
    if flight.truth is not None and flight.reference is not None:
        t, att = flight.truth
        tr, ref = flight.reference
        keep = (t >= 1.0) & (t <= tr[-1])
        e = att[keep] - np.column_stack([np.interp(t[keep], tr, ref[:, j]) for j in range(3)])
        e = wrapped(e)
        return np.sqrt(np.mean(e * e, axis=0))
    if flight.tracking is not None:
        t, e = flight.tracking
        e = e[t >= 1.0]
        return np.sqrt(np.mean(e * e, axis=0))
    return None


__all__ = ['MODEL_OFF', 'ROTORPY_VEHICLE', 'TRUTH', 'VEHICLE', 'RotorpyCheck', 'actuator_of',
           'airframe_yaml', 'flight', 'fly_on_rotorpy', 'rotorpy_check', 'rotorpy_ros_args',
           'rotorpy_truth',
           'identify_bag', 'readme_table', 'regenerate', 'render', 'ros_args', 'run',
           'summarize', 'tune', 'wilson']
