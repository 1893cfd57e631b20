"""
``dtdo bench identify``: how close, and how honest, identification is over many flights.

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

import json
import math
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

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
    from ..analysis.sysid import RotorActuator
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


def wilson(k, n, z=1.96):
    """Return the Wilson score interval of k successes in n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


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


def ros_flight(folder):
    """Record one flight over DDS and identify it as ``dtdo identify`` does; return figures."""
    import random

    from ..bags.identify import identify_bag
    from ..ros.ros_bench import record_flight

    os.makedirs(folder, exist_ok=True)
    vehicle = os.path.join(folder, 'vehicle.yaml')
    with open(vehicle, 'w', encoding='utf-8') as fh:
        fh.write(airframe_yaml())
    bag = os.path.join(folder, 'bag')
    codes = record_flight(190 + random.randrange(10), bag,
                          ('--params-file', vehicle, '-p', 'noise.angle_std:=0.001',
                           '-p', 'noise.rate_std:=0.001', '-p', 'disturbance.enabled:=false',
                           '-p', 'imu_rate:=250.0'),
                          ('--params-file', vehicle, '-p', 'sysid.amplitude:=0.2',
                           '-p', 'sysid.duration:=6.0', '-p', 'design.imu_rate:=250.0'),
                          seconds=28.0)
    res, _ = identify_bag(bag)
    return {'exit_codes': codes, **res.as_json()}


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


def run(seeds=20, workers=2, ros_folder=None):
    """Fly every case; return the results (rows, summary, the DDS flight)."""
    jobs = [(rate, seed, False) for rate in RATES for seed in range(seeds)]
    jobs += [(250.0, seed, True) for seed in range(max(1, seeds // 4))]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        rows = list(pool.map(_one, jobs))
    out = {'truth': TRUTH, 'rows': rows, 'summary': summarize(rows), 'seeds': seeds}
    if ros_folder:
        out['ros'] = ros_flight(ros_folder)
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
                  'bag. Commands act when they arrive (the recorder\'s receive time): their '
                  f'transport from the tick was {1e3 * ros.get("transport_median", 0):.2f} ms '
                  '(median).', '', '| quantity | truth | identified | 95% interval |',
                  '|---|---|---|---|']
        for k in ('ixx', 'iyy', 'izz', 'motor_time_constant', 'input_delay'):
            ci = ros.get(f'{k}_ci')
            truth = t[k] if k != 'input_delay' else None
            lines.append(f'| {k} | {"" if truth is None else f"{truth:.5g}"} | '
                         f'{"n/a" if ros.get(k) is None else f"{ros[k]:.5g}"} | '
                         f'{"n/a" if ci is None else f"[{ci[0]:.5g}, {ci[1]:.5g}]"} |')
        lines += ['', 'The delay over DDS has no truth to compare with: it is what the '
                  'controller should be designed for (`model.input_delay`).']
    return '\n'.join(lines) + '\n'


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


def regenerate(root, seeds=20, workers=2):
    """Run the benchmark and write benchmarks/identify.json and docs/identify.md."""
    results = run(seeds, workers, ros_folder=os.path.join(root, 'build', 'identify_flight'))
    for folder in ('benchmarks', 'docs'):
        os.makedirs(os.path.join(root, folder), exist_ok=True)
    with open(os.path.join(root, 'benchmarks', 'identify.json'), 'w', encoding='utf-8') as fh:
        json.dump(results, fh, indent=1)
    with open(os.path.join(root, 'docs', 'identify.md'), 'w', encoding='utf-8') as fh:
        fh.write(render(results))
    return results


__all__ = ['MODEL_OFF', 'TRUTH', 'VEHICLE', 'flight', 'readme_table', 'regenerate', 'render',
           'run', 'summarize', 'wilson']
