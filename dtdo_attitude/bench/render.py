"""
BENCHMARKS.md, the README's table and the plots, rendered from the recorded results.

Deterministic: a test re-renders BENCHMARKS.md from ``benchmarks/results.json``
and compares. The figures themselves come from :mod:`.benchmark`.
"""

import math
import os

import numpy as np

from .benchmark import (ANCHORS, CONTROLLERS, DTDO_VARIANTS, EXTRA, NOISE_SCENARIOS, TICKED,
                        SATURATION_BUDGET, _admissible, _fault_scenarios, _paper_design,
                        best_variant, evaluate, goals, ratio, test_set)


def _fmt(v, kind):
    if kind == 'diverged':
        return 'yes' if v else 'no'
    if v is None or (isinstance(v, float) and math.isinf(v)):
        return 'never' if kind == 'recovery' else 'inf'
    if kind == 'recovery':
        return f'{v:.2f}'
    if kind == 'peak_command':
        return f'{v:.2f}'
    return f'{v:.2e}'


def _names(results, vehicle=None):
    tuned = (results['tuned'][vehicle] if vehicle else
             {n for t in results['tuned'].values() for n in t})
    return [n for n in (*CONTROLLERS, *EXTRA, *ANCHORS, *TICKED) if n in tuned]


def _protocol_lines(results, best):
    p = results['protocol']
    return [
        f'- Paper model: continuous plant (RK4, 1 ms), 10 ms control period, |U| <= '
        f'{p["command_limit"]:g} control units per axis for every controller, the '
        "paper's erf reference and d1/d2 disturbances. Airframes: each file of "
        '`config/airframes/` (rigid body where the file says so, motor lag, mixer), its '
        'own command limit and the airframe scenario (0.2 rad waves, yaw erf to 0.5 rad).',
        f'- Every controller is tuned per vehicle ({", ".join(p["vehicles"])}) with the same '
        f'budget: {sum(p["budget"])} candidate gain sets ({p["budget"][0]} seeded random '
        f'draws in its own box, then {p["budget"][1]} around the best). Objective: the worst, '
        "over that vehicle's training set, of the mean RMS tracking error over the axes. A "
        'candidate that diverges or saturates (sits at the command limit for more than '
        f'{100 * SATURATION_BUDGET:g}% of the periods) in any training scenario is rejected; '
        'DTDO candidates are screened by the linear analysis on the training conditions '
        'first. Every candidate (but `dtdo_none`, the ablation without integral action) must '
        "also reject a constant additive fault of 20% of the vehicle's authority, holding "
        '(0.1, -0.1, 0.05) rad: error below 1e-4 rad on every axis 3 s after the step. Each '
        "test case flies its vehicle's gains; the test set is never seen in tuning. Where a "
        'test case measures through an Imu stream, its vehicle is tuned a second time with '
        'the same budget (`NAME_stream`): the training set measured through the stream that '
        "vehicle's stack delivers (PX4's 100 Hz odometry; the crazyflie's 250 Hz Imu), "
        "another realization than the test cases', with the BMI088's noise, and the stream "
        'cases fly those gains (a controller tuned on the tick is not what anyone flies on '
        'a 100 Hz stream). Each baseline flies them with its vehicle\'s tick-tuned gains too '
        '(`pid_tick`, `indi_tick`, `ladrc_tick`, untuned there): tuned through the stream a '
        'baseline trades fault rejection for noise, so the best baseline of a stream case is '
        'the best of both.',
        "- Baselines as their real implementations have them: `pid` is PX4's attitude and "
        'rate controllers (rate limit, PX4\'s 2nd-order low-pass on the D term at '
        "`IMU_DGYRO_CUTOFF` 20 Hz, its I-factor, per-axis integrator limit as a fraction of "
        'the authority, tuned, PX4 default 0.3, and anti-windup on saturation); LADRC with '
        "Gao's observer bandwidth omega_o = k omega_c, k in [3, 10]; INDI with the actuator "
        "model (the airframe's motor lag) in the input feedback (Smeur et al. 2016).",
        "- Anchors, untuned, on the vehicle they ship for, at their source's loop rate: "
        "`pid_px4` is PX4's shipped `MC_*` defaults (main 02e73e3b6f: `MC_ROLL_P` 4, "
        '`MC_ROLLRATE_P/I/D` 0.15/0.2/0.003, yaw 2.8 and 0.2/0.1/0, integrator limits 0.3, '
        'rate limits 220/220/200 deg/s, `IMU_GYRO_CUTOFF` 40 Hz, `IMU_DGYRO_CUTOFF` 20 Hz, '
        "`MC_YAW_TQ_CUTOFF` 2 Hz) at 800 Hz on `px4_sih`, its normalized torque made into "
        "N m by PX4's allocation of the SIH rotors; `pid_crazyflie` is the Crazyflie "
        "firmware's `controller_pid` (platform_defaults_cf2.h: attitude 6/3/0, rate "
        '250/500/2.5, yaw 6/1/0.35 and 120/16.7/0, its integration limits, int16 output '
        'through the legacy mixer) at 500 Hz on `crazyflie`. Sources: '
        '`dtdo_attitude/bench/anchors.py`. Both get the reference rates fed forward, as '
        'every controller here does.',
        "- DTDO variants: `dtdo` (the paper's exact estimate), `dtdo_q` (with the "
        '`observer.bandwidth` Q-filter, tuned), `dtdo_none` (no observer), `dtdo_default` '
        "(not tuned: the node's `gains: auto` design, as a node started without parameters "
        f"flies it: on the paper's model a1 = zeta = {_paper_design()['a1']:g} with a "
        f"{_paper_design()['observer_bandwidth']:g} Hz `observer.bandwidth`, on "
        "each airframe the design the node makes from the file's physics over its defaults "
        "(`controller --ros-args --params-file config/airframes/NAME.yaml`: designed for its "
        "3 ms `model.input_delay`, and flown, like every controller here, on the case's plant "
        "without transport delay). On lagging airframes every DTDO variant uses that design's "
        '`lag_compensation`.',
        f'- Test figures over t >= the event ({p["fault_time"]:g} s on the paper model, 5 s on '
        'airframes): RMS and peak of the worst axis (rad), recovery time (s until the error '
        'stays within 1 mrad), peak |U| as a fraction of the limit, diverged (state beyond '
        f'1e3), for sensor-noise draw 0; every case is flown under {p["draws"]} noise draws '
        "and the ratios give their spread. Ratios are the controller's RMS over the shipped "
        f"configuration's (`{best}`, untuned, what the node flies)."]


def _tuned_lines(results):
    lines = ['## Tuned gains, per vehicle', '',
             '| vehicle | controller | gains | training objective (rad) | admissible | '
             'evaluations |', '|---|---|---|---|---|---|']
    for v in results['protocol']['vehicles']:
        for n in _names(results, v):
            tu = results['tuned'][v][n]
            g = ', '.join(f'{k}={_gain(val)}' for k, val in sorted(tu['gains'].items()))
            if n == 'dtdo_default':
                g = _flown_default(v, g)
            lines.append(f'| {v} | {n} | {g} | {_fmt(tu["objective"], "rms")} | '
                         f'{"yes" if tu["admissible"] else "no"} | {tu["evaluations"]} |')
    lines += ['', 'A controller marked not admissible had no candidate that kept every rule '
              '(off the command limit in every training scenario, and the constant fault '
              'rejected); it is shown with its best bounded candidate, the rules on the limit '
              'waived (a figure taken on the limit moves by a few percent with the size of the '
              'tuning batch: such runs are chaotic in the last bits). An anchor is not tuned: '
              'its row says whether its shipped gains keep the rules.']
    return lines


def _flown_default(vehicle, gains):
    """Return what ``dtdo_default`` flies on ``vehicle``: the design on an airframe."""
    from .benchmark import base_vehicle, shipped_gains

    vehicle = base_vehicle(vehicle)
    if vehicle == 'paper':
        d = _paper_design()
        return (f'a1={_gain(d["a1"])}, zeta={_gain(d["zeta"])}, observer.bandwidth='
                f'{_gain(d["observer_bandwidth"])} Hz (the node\'s gains: auto design)')
    d = shipped_gains(vehicle)  # the node's gains: auto design from the file's physics
    return (f'a1={_gain(d.a1[0])}, zeta={_gain(d.zeta[0])}, observer.bandwidth='
            f'{_gain(d.observer_bandwidth)} Hz, lag_compensation={_gain(d.lag_compensation)} '
            "(the node's gains: auto design with the file)")


def _gain(value):
    if isinstance(value, (list, tuple)):
        return '(' + ', '.join(f'{v:.4g}' for v in value) + ')'
    return f'{value:.4g}'


def _training_lines(results):
    lines = ['', '## Training sets (seen in tuning): whole-run RMS, worst axis (rad), and the '
             'fraction of periods at the command limit', '']
    for v in results['protocol']['vehicles']:
        cases = results['training_set'][v]
        lines += [f'### {v}', '', '| controller | ' + ' | '.join(s for s, _ in cases) + ' |',
                  '|---|' + '---|' * len(cases)]
        for n in _names(results, v):
            row = results['training'][v][n]
            lines.append(f'| {n} | ' + ' | '.join(
                ('diverged' if row[s]['diverged'] else
                 f'{_fmt(row[s]["rms"], "rms")} ({100 * row[s]["saturated_fraction"]:.0f}%)')
                for s, _ in cases) + ' |')
        lines += ['', 'Training scenarios: ' + '; '.join(f'`{s}`: {d}' for s, d in cases) + '.',
                  '']
    return lines


def _test_lines(results, best):
    lines = ['## Test set (held out)', '']
    for scen, desc, vehicle in results['scenarios']:
        lines += [f'### {scen}: {desc} (gains of `{vehicle}`)', '',
                  f'| controller | RMS (rad) | x {best} | peak (rad) | recovery (s) | '
                  'peak U / limit | diverged |', '|---|---|---|---|---|---|---|']
        d = results['table'][best][scen]['rms']
        for n in _names(results, vehicle):
            row = results['table'][n][scen]
            r = row['rms'] / d if d and math.isfinite(row['rms']) else math.inf
            lines.append(f'| {n} | {_fmt(row["rms"], "rms")} | {r:.2f} | '
                         f'{_fmt(row["peak"], "peak")} | {_fmt(row["recovery"], "recovery")} | '
                         f'{_fmt(row["peak_command"], "peak_command")} | '
                         f'{_fmt(row["diverged"], "diverged")} |')
        lines.append('')
    return lines


def ratio_rows(results):
    """Return ``[(scenario, {variant: (ratio, low, high) or None if diverged})]``."""
    t = results['table']
    out = []
    for s in [*_fault_scenarios(results), *NOISE_SCENARIOS]:
        out.append((s, {v: None if t[v][s]['diverged'] else ratio(results, s, v)[1:]
                        for v in DTDO_VARIANTS if v in t}))
    return out


def render_markdown(results, plots=(), sitl_runs=()):
    """
    Return BENCHMARKS.md text for ``results`` (deterministic: tests re-render it).

    ``sitl_runs`` are the PX4 SITL runs on record (:mod:`~dtdo_attitude.bench.sitl`).
    """
    best = best_variant(results)
    lines = ['# Benchmarks: DTDO against the controllers people fly today', '',
             'Generated by `dtdo bench controllers` from `benchmarks/results.json`; do not edit',
             'by hand (a test re-renders this file from the results and compares).', '',
             '## Protocol', '', *_protocol_lines(results, best), '',
             *_tuned_lines(results), *_training_lines(results), *_test_lines(results, best)]
    lines += ['## Goals (measured, met or not)', '']
    lines += [f'- {"met" if ok else "NOT met"}: {text}' for text, ok in goals(results)]
    variants = [v for v in DTDO_VARIANTS if v in results['table']]
    lines += ['', 'Every DTDO variant against the best baseline, tuned or shipped, on each '
              'scenario: best baseline RMS / variant RMS, noise draw 0 (min-max over the '
              'draws); the goal is >= 2 on faults, >= 1 on noise:', '',
              '| scenario | ' + ' | '.join(
                  f'{v}{"" if _admissible(results, v) else " (not admissible)"}'
                  for v in variants) + ' |', '|---|' + '---|' * len(variants)]
    for s, cells in ratio_rows(results):
        lines.append(f'| {s} | ' + ' | '.join(
            'diverged' if cells[v] is None else
            f'{cells[v][0]:.2f} ({cells[v][1]:.2f}-{cells[v][2]:.2f})' for v in variants) + ' |')
    if 'twins' in results:
        from .twins import render
        lines += [''] + render(results['twins'])
    if sitl_runs:
        from .sitl import render
        lines += [''] + render(sitl_runs)
    if plots:
        lines += ['', '## Plots', ''] + [f'![{os.path.basename(q)}]({q})' for q in plots]
    return '\n'.join(lines) + '\n'


def readme_table(results):
    """Return the README's benchmark table (a test checks the README shows exactly this)."""
    best = best_variant(results)
    t = results['table']
    lines = [f'| case (gains of) | {best} (rad) | best baseline, tuned or shipped (rad) | '
             'ratio (noise draws) |', '|---|---|---|---|']
    for s in [*_fault_scenarios(results), *NOISE_SCENARIOS]:
        vehicle = next(v for name, _, v in results['scenarios'] if name == s)
        base, r, lo, hi = ratio(results, s, best)
        lines.append(f'| {s} ({vehicle}) | {t[best][s]["rms"]:.2e} | {base} '
                     f'{t[base][s]["rms"]:.2e} | {r:.2f}x ({lo:.2f}-{hi:.2f}) |')
    return lines


def _case_plot(results, case, folder, seed):
    """Write one test case's error traces, every controller on its vehicle's gains."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 3.6))
    for n in _names(results, case.vehicle):
        g = {k: np.array([v]) for k, v in results['tuned'][case.vehicle][n]['gains'].items()}
        res = evaluate(n, g, case, seed=seed, history=True)
        e = np.abs(res.history['error'][:, 0, :]).max(axis=1)
        ax.semilogy(res.history['t'], np.minimum(e, 10.0) + 1e-9, lw=0.8, label=n)
    ax.axvline(float(case.cond.fault_onset[0]), color='0.5', ls=':')
    ax.set_xlabel('time (s)')
    ax.set_ylabel('|error|, worst axis (rad)')
    ax.set_title(f'{case.name}: {case.description}', fontsize=9)
    ax.legend(ncol=5, fontsize=7)
    ax.grid(alpha=0.3, which='both')
    fig.tight_layout()
    path = os.path.join(folder, f'case_{case.name}.png')
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plots(results, folder, seed=1, workers=2):
    """Write the comparison plots, the cases on ``workers`` processes; return their paths."""
    from concurrent.futures import ProcessPoolExecutor

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    os.makedirs(folder, exist_ok=True)
    names = _names(results)
    scen = [s[0] for s in results['scenarios']]
    fig, ax = plt.subplots(figsize=(12, 4.8))
    width = 0.8 / len(names)
    for i, n in enumerate(names):
        vals = [min(results['table'][n][s]['rms'], 10.0) if s in results['table'][n]
                else np.nan for s in scen]
        ax.bar(np.arange(len(scen)) + i * width, vals, width, label=n)
    ax.set_yscale('log')
    ax.set_xticks(np.arange(len(scen)) + 0.4)
    ax.set_xticklabels(scen, rotation=30, ha='right')
    ax.set_ylabel('post-event RMS, worst axis (rad)')
    ax.set_title('Held-out test set, every controller tuned per vehicle; anchors untuned')
    ax.legend(ncol=5)
    ax.grid(alpha=0.3, axis='y')
    fig.tight_layout()
    bar = os.path.join(folder, 'rms_by_scenario.png')
    fig.savefig(bar, dpi=100)
    plt.close(fig)
    cases = test_set()
    if workers <= 1:
        return [bar] + [_case_plot(results, c, folder, seed) for c in cases]
    n = len(cases)
    with ProcessPoolExecutor(workers) as pool:  # each case re-flies every controller
        return [bar] + list(pool.map(_case_plot, [results] * n, cases, [folder] * n,
                                     [seed] * n))
