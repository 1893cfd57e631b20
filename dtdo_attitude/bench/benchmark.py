"""
Head-to-head benchmark of the DTDO law against PID (PX4), INDI and LADRC.

Protocol (also written into BENCHMARKS.md):

1. Same conditions for every controller: continuous plant (RK4, 1 ms), 10 ms
   control period, |U| <= :data:`COMMAND_LIMIT` per axis, the paper's
   reference and disturbances, the same sensor noise during tuning.
2. Same tuning budget: :data:`BUDGET` candidate gain sets per controller,
   drawn by a seeded search over that controller's own box
   (:data:`SEARCH`), on the nominal scenario only (no fault); the objective
   is the mean RMS tracking error over the three axes, candidates that
   diverge are rejected (DTDO candidates are rejected by the linear
   analysis before simulating). The fault scenarios are never seen in tuning.
3. Every tuned controller then runs every scenario of :func:`scenarios`.
"""

import json
import math
import os
from dataclasses import dataclass

import numpy as np

from ..bench.baselines import CONTROLLERS, make
from ..sim.batch import ADDITIVE, LOSS, STUCK, Conditions, simulate_batch
from ..core import defaults as D
from ..core.model import QuadModel

COMMAND_LIMIT = 30.0                       # control units, every axis, every controller
TUNING_NOISE = 1e-4                        # rad (and 10x that in rad/s), during tuning
TUNING_DURATION = 15.0
DURATION = 30.0
FAULT_TIME = 10.0
BUDGET = (64, 32)                          # random draws, then local draws around the best
SEARCH = {  # name: {gain: (low, high, 'lin' | 'log')}
    'dtdo': {'a1': (-0.95, 0.95, 'lin'), 'zeta': (-0.95, 0.95, 'lin')},
    'dtdo_none': {'a1': (-0.95, 0.95, 'lin'), 'zeta': (-0.95, 0.95, 'lin')},
    'pid': {'kp_att': (1.0, 30.0, 'log'), 'kp_rate': (5.0, 150.0, 'log'),
            'ki_rate': (1.0, 500.0, 'log'), 'kd_rate': (0.01, 3.0, 'log')},
    'indi': {'kp_att': (1.0, 40.0, 'log'), 'kp_rate': (5.0, 150.0, 'log'),
             'cutoff': (10.0, 140.0, 'log')},
    'ladrc': {'omega_c': (2.0, 60.0, 'log'), 'omega_o': (5.0, 120.0, 'log')},
}


def scenarios():
    """Return ``[(name, description, Conditions of one run)]`` (all on the continuous plant)."""
    def one(**kw):
        return Conditions.nominal(1, fault_onset=FAULT_TIME, **kw)

    roll = [[True, False, False]]
    return [
        ('paper_fault', "the paper's additive fault mu -> (5, 5, 5), tau 1 s",
         one(fault_type=ADDITIVE, fault_magnitude=[[5.0, 5.0, 5.0]])),
        ('torque_step', 'step torque of 30% of authority (9 units) on every axis',
         one(step_torque=[[0.3 * COMMAND_LIMIT] * 3])),
        ('loss_50_roll', '50% loss of effectiveness on roll',
         one(fault_type=LOSS, fault_magnitude=[[0.5, 0.0, 0.0]], fault_axes=roll)),
        ('stuck_roll', 'roll actuator stuck at 0 (no roll authority)',
         one(fault_type=STUCK, fault_magnitude=[[0.0, 0.0, 0.0]], fault_axes=roll)),
        ('noise_0.1mrad', 'paper disturbances + 0.1 mrad / 1 mrad/s noise',
         one(noise_angle=1e-4, noise_rate=1e-3)),
        ('noise_1mrad', 'paper disturbances + 1 mrad / 10 mrad/s noise',
         one(noise_angle=1e-3, noise_rate=1e-2)),
        ('delay_10pct', 'input delay 0.1 T0 (1 ms)', one(delay=0.1)),
        ('delay_30pct', 'input delay 0.3 T0 (3 ms)', one(delay=0.3)),
        ('inertia_+20pct', 'true inertia 20% above the model', one(inertia_scale=1.2)),
        ('inertia_-20pct', 'true inertia 20% below the model', one(inertia_scale=0.8)),
    ]


def draw_candidates(space, n, rng, center=None, spread=0.3):
    out = {}
    for name, (lo, hi, kind) in space.items():
        if center is None:
            u = rng.random(n)
            v = lo * (hi / lo) ** u if kind == 'log' else lo + (hi - lo) * u
        elif kind == 'log':
            v = center[name] * np.exp(spread * rng.standard_normal(n))
        else:
            v = center[name] + spread * (hi - lo) * 0.2 * rng.standard_normal(n)
        out[name] = np.clip(v, lo, hi)
    return out


def feasible(name, gains, model):
    """Reject DTDO candidates the linear analysis finds unstable (no simulation spent)."""
    n = len(next(iter(gains.values())))
    if not name.startswith('dtdo'):
        return np.ones(n, dtype=bool)
    from ..core.controller import DtdoGains
    from ..analysis.stability import analyze
    ok = np.zeros(n, dtype=bool)
    for i in range(n):
        g = DtdoGains(a1=(gains['a1'][i],) * 3, zeta=(gains['zeta'][i],) * 3,
                      use_observer=name == 'dtdo', discretization='zoh')
        ok[i] = analyze(model, g, 'zoh').spectral_radius < 1.0
    return ok


def evaluate(name, gains, cond, model=None, duration=DURATION, seed=0, history=False):
    """Simulate controller ``name`` with per-run ``gains`` (arrays) on ``cond``."""
    model = model or QuadModel()
    ctrl = make(name, model, gains, COMMAND_LIMIT)
    return simulate_batch(ctrl, model, cond, duration, command_limit=COMMAND_LIMIT,
                          seed=seed, history=history)


def tune(name, model=None, seed=1, budget=BUDGET, duration=TUNING_DURATION):
    """Return ``(best gains, objective, evaluations)`` for ``name`` on the nominal scenario."""
    model = model or QuadModel()
    rng = np.random.default_rng(seed)
    best, best_score, evals = None, math.inf, 0
    for stage, n in enumerate(budget):
        gains = draw_candidates(SEARCH[name], n, rng, None if stage == 0 or best is None else best)
        ok = feasible(name, gains, model)
        score = np.full(n, math.inf)
        if ok.any():
            sub = {k: v[ok] for k, v in gains.items()}
            cond = Conditions.nominal(int(ok.sum()), fault_onset=math.inf,
                                      noise_angle=TUNING_NOISE, noise_rate=10 * TUNING_NOISE)
            res = evaluate(name, sub, cond, model, duration, seed=seed)
            s = np.where(res.diverged, math.inf, res.rms_pre.mean(axis=1))
            score[ok] = s
        evals += n
        i = int(np.argmin(score))
        if score[i] < best_score:
            best_score, best = float(score[i]), {k: float(v[i]) for k, v in gains.items()}
    return best, best_score, evals


@dataclass
class Row:
    """Figures of one controller on one scenario (post-fault window, rad, s, control units)."""

    rms: float
    peak: float
    recovery: float
    peak_command: float
    diverged: bool


# Untuned: the ROS node's defaults (core.defaults), shown beside the protocol's controllers.
EXTRA = {'dtdo_default': ('dtdo', {'a1': D.NODE_A1[0], 'zeta': D.NODE_ZETA[0]})}


def controller_kind(name):
    return EXTRA[name][0] if name in EXTRA else name


def run(seed=1, budget=BUDGET):
    """
    Tune every controller and run every scenario; return the results mapping.

    ``dtdo_default`` (the ROS node's defaults, chosen for delay margin, not tuned
    here) is reported beside the protocol's five for reference.
    """
    model = QuadModel()
    tuned = {}
    for name in CONTROLLERS:
        gains, score, evals = tune(name, model, seed, budget)
        tuned[name] = {'gains': gains, 'nominal_rms': score, 'evaluations': evals}
    for name, (kind, gains) in EXTRA.items():
        cond = Conditions.nominal(1, fault_onset=math.inf, noise_angle=TUNING_NOISE,
                                  noise_rate=10 * TUNING_NOISE)
        res = evaluate(kind, gains, cond, model, TUNING_DURATION, seed=seed)
        tuned[name] = {'gains': gains, 'nominal_rms': float(res.rms_pre.mean()),
                       'evaluations': 0}
    scen = scenarios()
    cond = Conditions.concat([c for _, _, c in scen])
    table = {}
    for name in tuned:
        gains = {k: np.full(cond.n, v) for k, v in tuned[name]['gains'].items()}
        res = evaluate(controller_kind(name), gains, cond, model, seed=seed)
        table[name] = {s[0]: {'rms': float(np.max(res.rms_post[i])),
                              'peak': float(np.max(res.peak_post[i])),
                              'recovery': float(res.recovery_time[i]),
                              'peak_command': float(np.max(res.peak_command[i])),
                              'diverged': bool(res.diverged[i])}
                       for i, s in enumerate(scen)}
    return {'protocol': {'command_limit': COMMAND_LIMIT, 'tuning_noise': TUNING_NOISE,
                         'tuning_duration': TUNING_DURATION, 'duration': DURATION,
                         'fault_time': FAULT_TIME, 'budget': list(budget), 'seed': seed,
                         'search': SEARCH},
            'scenarios': [[s[0], s[1]] for s in scen], 'tuned': tuned, 'table': table}


def _fmt(v, kind):
    if kind == 'diverged':
        return 'yes' if v else 'no'
    if v is None or (isinstance(v, float) and math.isinf(v)):
        return 'never' if kind == 'recovery' else 'inf'
    if kind == 'recovery':
        return f'{v:.2f}'
    if kind == 'peak_command':
        return f'{v:.1f}'
    return f'{v:.2e}'


def goals(results):
    """Return the goal checks as ``[(text, met)]``."""
    t = results['table']
    d = t['dtdo']['paper_fault']['rms']
    out = [(f'dtdo post-fault RMS >= 10x lower than pid on the paper fault '
            f'(ratio {t["pid"]["paper_fault"]["rms"] / d:.1f}x)',
            t['pid']['paper_fault']['rms'] >= 10 * d)]
    for other in ('indi', 'ladrc'):
        r = t[other]['paper_fault']['rms'] / d
        out.append((f'dtdo post-fault RMS >= 3x lower than {other} on the paper fault '
                    f'(ratio {r:.1f}x)', r >= 3.0))
    div = [s for s, row in t['dtdo'].items() if row['diverged']]
    out.append(('no divergence of dtdo in any scenario' +
                (f' (diverged: {", ".join(div)})' if div else ''), not div))
    return out


def render_markdown(results, plots=()):
    """Return BENCHMARKS.md text for ``results`` (deterministic: tests re-render it)."""
    names = [n for n in (*CONTROLLERS, *EXTRA) if n in results['table']]
    lines = ['# Benchmarks: DTDO against the controllers people fly today', '',
             'Generated by `dtdo bench controllers` from `benchmarks/results.json`; do not edit',
             'by hand (a test re-renders this file from the results and compares).', '',
             '## Protocol', '',
             f'- Continuous plant (RK4, 1 ms), 10 ms control period, |U| <= '
             f'{results["protocol"]["command_limit"]:g} control units per axis for every '
             f'controller, the paper\'s erf reference and d1/d2 disturbances.',
             f'- Same tuning budget for every controller: {sum(results["protocol"]["budget"])} '
             f'candidate gain sets ({results["protocol"]["budget"][0]} seeded random draws in '
             f'its own box, then {results["protocol"]["budget"][1]} around the best), on the '
             f'nominal scenario only (no fault, '
             f'{results["protocol"]["tuning_noise"] * 1e3:g} mrad sensor noise, '
             f'{results["protocol"]["tuning_duration"]:g} s); objective: mean RMS tracking '
             f'error over the axes; diverging candidates rejected (DTDO ones by the linear '
             f'analysis, before simulating). Fault scenarios are unseen during tuning.',
             f'- Scenarios: {results["protocol"]["duration"]:g} s, event at '
             f'{results["protocol"]["fault_time"]:g} s; figures over t >= the event: RMS and '
             f'peak of the worst axis (rad), recovery time (s until the error stays within '
             f'1 mrad), peak |U|, diverged (state beyond 1e3). A controller pinned at the '
             f'command limit with a large error is bounded, not diverged: read the RMS. '
             f'Ratios are the controller\'s RMS over dtdo\'s.',
             '- `dtdo_default` is not part of the protocol: the ROS node\'s defaults '
             f'(a1 = zeta = {D.NODE_A1[0]:g}, picked for a 0.47 T0 delay margin), shown for '
             'reference.',
             '',
             '## Tuned gains', '', '| controller | gains | nominal RMS (rad) | evaluations |',
             '|---|---|---|---|']
    for n in names:
        tu = results['tuned'][n]
        g = ', '.join(f'{k}={v:.4g}' for k, v in sorted(tu['gains'].items()))
        lines.append(f'| {n} | {g} | {tu["nominal_rms"]:.2e} | {tu["evaluations"]} |')
    lines += ['', '## Results', '']
    for scen, desc in results['scenarios']:
        lines += [f'### {scen}: {desc}', '',
                  '| controller | RMS (rad) | x dtdo | peak (rad) | recovery (s) | peak U | '
                  'diverged |', '|---|---|---|---|---|---|---|']
        d = results['table']['dtdo'][scen]['rms']
        for n in names:
            row = results['table'][n][scen]
            ratio = row['rms'] / d if d and math.isfinite(row['rms']) else math.inf
            lines.append(f'| {n} | {_fmt(row["rms"], "rms")} | {ratio:.1f} | '
                         f'{_fmt(row["peak"], "peak")} | {_fmt(row["recovery"], "recovery")} | '
                         f'{_fmt(row["peak_command"], "peak_command")} | '
                         f'{_fmt(row["diverged"], "diverged")} |')
        lines.append('')
    lines += ['## Goals (measured, met or not)', '']
    lines += [f'- {"met" if ok else "NOT met"}: {text}' for text, ok in goals(results)]
    if plots:
        lines += ['', '## Plots', ''] + [f'![{os.path.basename(p)}]({p})' for p in plots]
    return '\n'.join(lines) + '\n'


def plots(results, folder, seed=1):
    """Write the comparison plots; return their paths relative to the repository."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    os.makedirs(folder, exist_ok=True)
    names = [n for n in (*CONTROLLERS, *EXTRA) if n in results['table']]
    scen = [s for s, _ in results['scenarios']]
    fig, ax = plt.subplots(figsize=(11, 4.5))
    width = 0.8 / len(names)
    for i, n in enumerate(names):
        vals = [min(results['table'][n][s]['rms'], 10.0) for s in scen]
        ax.bar(np.arange(len(scen)) + i * width, vals, width, label=n)
    ax.set_yscale('log')
    ax.set_xticks(np.arange(len(scen)) + 0.4)
    ax.set_xticklabels(scen, rotation=30, ha='right')
    ax.set_ylabel('post-event RMS, worst axis (rad)')
    ax.legend(ncol=5)
    ax.grid(alpha=0.3, axis='y')
    fig.tight_layout()
    bar = os.path.join(folder, 'rms_by_scenario.png')
    fig.savefig(bar, dpi=100)
    plt.close(fig)
    cond = scenarios()[0][2]
    fig, ax = plt.subplots(figsize=(9, 4))
    for n in names:
        g = {k: np.array([v]) for k, v in results['tuned'][n]['gains'].items()}
        res = evaluate(controller_kind(n), g, cond, seed=seed, history=True)
        e = np.abs(res.history['error'][:, 0, :]).max(axis=1)
        ax.semilogy(res.history['t'], e + 1e-9, lw=0.9, label=n)
    ax.axvline(FAULT_TIME, color='0.5', ls=':')
    ax.set_xlabel('time (s)')
    ax.set_ylabel('|tracking error|, worst axis (rad)')
    ax.set_title("Paper fault scenario, continuous plant, tuned controllers")
    ax.legend()
    ax.grid(alpha=0.3, which='both')
    fig.tight_layout()
    ts = os.path.join(folder, 'paper_fault_error.png')
    fig.savefig(ts, dpi=100)
    plt.close(fig)
    return [bar, ts]


def regenerate(root, seed=1, budget=BUDGET):
    """Run everything and write ``benchmarks/results.json``, the plots and BENCHMARKS.md."""
    results = run(seed, budget)
    folder = os.path.join(root, 'benchmarks')
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, 'results.json'), 'w', encoding='utf-8') as fh:
        json.dump(results, fh, indent=1, sort_keys=True)
    paths = [os.path.relpath(p, root) for p in plots(results, folder, seed)]
    with open(os.path.join(root, 'BENCHMARKS.md'), 'w', encoding='utf-8') as fh:
        fh.write(render_markdown(results, paths))
    package = os.path.join(root, 'dtdo_attitude', 'bench')
    if os.path.isdir(package):  # the source tree: refresh the gains the CLI ships
        write_tuned_gains(results, os.path.join(package, TUNED_GAINS_FILE))
    return results


TUNED_GAINS_FILE = 'tuned_gains.json'


def write_tuned_gains(results, path):
    """Write ``{controller: gains}`` of a benchmark run (package data of the CLI)."""
    gains = {k: v['gains'] for k, v in results['tuned'].items()}
    with open(path, 'w', encoding='utf-8') as fh:
        json.dump({'seed': results['protocol']['seed'], 'gains': gains}, fh, indent=1,
                  sort_keys=True)
        fh.write('\n')


def tuned_gains():
    """Return the benchmark-tuned gains installed with the package (``{}`` if absent)."""
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), TUNED_GAINS_FILE)
    try:
        with open(path, encoding='utf-8') as fh:
            return json.load(fh)['gains']
    except (OSError, KeyError, ValueError):
        return {}
