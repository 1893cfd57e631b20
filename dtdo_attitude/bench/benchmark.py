"""
Head-to-head benchmark of the DTDO law against PID (PX4), INDI and LADRC.

Protocol (also written into BENCHMARKS.md):

1. Same conditions for every controller: 10 ms control period, the same
   per-axis command limit, the same sensor noise, the same plants.
2. Same tuning budget: :data:`BUDGET` candidate gain sets per controller,
   drawn by a seeded search over that controller's own box (:data:`SEARCH`).
   The objective is robust: the worst, over the **training set**
   (:func:`training_set`), of the mean RMS tracking error over the axes. A
   candidate that diverges or reaches the command limit in any training
   scenario is rejected; DTDO candidates are screened by the linear analysis
   on the training conditions before any simulation.
3. The **test set** (:func:`test_set`) is never seen in tuning: faults, noise,
   delay and inertia beyond the training range, every airframe of
   ``config/airframes/`` and a per-rotor loss on the rigid-body plant.
"""

import functools
import json
import math
import os
from dataclasses import dataclass

import numpy as np

from ..bench.baselines import make
from ..sim.batch import ADDITIVE, LOSS, Conditions, simulate_batch
from ..core import defaults as D
from ..core.model import QuadModel

COMMAND_LIMIT = 30.0                       # control units, every axis, on the paper's model
TUNING_NOISE = 1e-4                        # rad (and 10x that in rad/s), in every scenario
TUNING_DURATION = 15.0
DURATION = 30.0
FAULT_TIME = 10.0
LAG_AIRFRAME = 'px4_sih'                   # the lagging airframe of the training set
BUDGET = (64, 32)                          # random draws, then local draws around the best
SATURATION_BUDGET = 0.02                   # fraction of periods a candidate may sit at the limit
CONTROLLERS = ('dtdo', 'dtdo_q', 'dtdo_none', 'pid', 'indi', 'ladrc')
SEARCH = {  # name: {gain: (low, high, 'lin' | 'log')}
    # DTDO: real, non-alternating closed-loop poles at -a1, -zeta in (0, 0.95].
    'dtdo': {'a1': (-0.95, 0.0, 'lin'), 'zeta': (-0.95, 0.0, 'lin')},
    'dtdo_q': {'a1': (-0.95, 0.0, 'lin'), 'zeta': (-0.95, 0.0, 'lin'),
               'observer_bandwidth': (1.0, 50.0, 'log')},
    'dtdo_none': {'a1': (-0.95, 0.0, 'lin'), 'zeta': (-0.95, 0.0, 'lin')},
    'pid': {'kp_att': (1.0, 30.0, 'log'), 'kp_rate': (5.0, 150.0, 'log'),
            'ki_rate': (1.0, 500.0, 'log'), 'kd_rate': (0.01, 3.0, 'log'),
            'integrator_fraction': (0.05, 1.0, 'lin')},
    'indi': {'kp_att': (1.0, 40.0, 'log'), 'kp_rate': (5.0, 150.0, 'log'),
             'cutoff': (10.0, 140.0, 'log')},
    'ladrc': {'omega_c': (2.0, 60.0, 'log'), 'observer_ratio': (3.0, 10.0, 'lin')},
}
# Untuned: the ROS configuration (node defaults; an airframe file's gains on its airframe).
EXTRA = {'dtdo_default': ('dtdo', {'a1': D.NODE_A1[0], 'zeta': D.NODE_ZETA[0]})}
FAULT_SCENARIOS = ('paper_fault', 'torque_step', 'loss_50_roll', 'rotor_loss_30')
NOISE_SCENARIOS = ('noise_1mrad',)


def controller_kind(name):
    """Return the batch controller that ``name`` (a protocol or extra name) runs."""
    return EXTRA[name][0] if name in EXTRA else 'dtdo' if name == 'dtdo_q' else name


@dataclass(frozen=True)
class Case:
    """
    One benchmark scenario: a batch of one run on one plant.

    ``airframe`` None flies the paper's model on the continuous plant (RK4,
    1 ms) with the paper's erf reference and d1/d2 disturbances; otherwise
    the named airframe (rigid body where the file says so) with its
    scenario's wave reference and command limit.
    """

    name: str
    description: str
    cond: Conditions
    airframe: str = None
    motor_scale: float = 1.0
    duration: float = DURATION


def _paper(name, description, duration=DURATION, **kw):
    kw.setdefault('noise_angle', TUNING_NOISE)
    kw.setdefault('noise_rate', 10 * TUNING_NOISE)
    return Case(name, description, Conditions.nominal(1, fault_onset=kw.pop('fault_onset',
                                                                            FAULT_TIME), **kw),
                duration=duration)


def training_set():
    """Return the :class:`Case` list tuning sees (no fault; whole-run RMS)."""
    none = math.inf
    return [
        _paper('nominal', 'nominal, 0.1 mrad / 1 mrad/s noise', TUNING_DURATION,
               fault_onset=none),
        _paper('delay_30pct', 'input delay 0.3 T0', TUNING_DURATION, fault_onset=none,
               delay=0.3),
        _paper('inertia_-20pct', 'true inertia 20% below the model', TUNING_DURATION,
               fault_onset=none, inertia_scale=0.8),
        _airframe('px4_sih_lag_2x', f'{LAG_AIRFRAME} rigid body, motors 2x slower than the '
                  'model', LAG_AIRFRAME, fault=False, motor_scale=2.0),
    ]


def _airframe(name, description, airframe, fault=True, rotor_loss=None, motor_scale=1.0):
    scen = _scenario(airframe, motor_scale)
    kw = dict(fault_onset=scen.fault.onset_time if fault or rotor_loss else math.inf,
              disturbance_amplitude=0.0, noise_angle=TUNING_NOISE, noise_rate=10 * TUNING_NOISE)
    if fault:
        kw.update(fault_type=ADDITIVE, fault_magnitude=[scen.fault.magnitude],
                  fault_time_constant=scen.fault.time_constant)
    if rotor_loss is not None:
        kw['rotor_loss'] = [rotor_loss]
    return Case(name, description, Conditions.nominal(1, **kw), airframe, motor_scale,
                scen.duration)


def test_set():
    """Return the held-out :class:`Case` list (figures from the event on)."""
    roll = [[True, False, False]]
    out = [
        _paper('paper_fault', "the paper's additive fault mu -> (5, 5, 5), tau 1 s",
               fault_type=ADDITIVE, fault_magnitude=[[5.0, 5.0, 5.0]]),
        _paper('torque_step', 'step torque of 30% of authority (9 units) on every axis',
               step_torque=[[0.3 * COMMAND_LIMIT] * 3]),
        _paper('loss_50_roll', '50% loss of effectiveness on roll',
               fault_type=LOSS, fault_magnitude=[[0.5, 0.0, 0.0]], fault_axes=roll),
        _paper('noise_1mrad', 'paper disturbances + 1 mrad / 10 mrad/s noise',
               noise_angle=1e-3, noise_rate=1e-2),
        _paper('delay_50pct', 'input delay 0.5 T0 (5 ms)', delay=0.5),
        _paper('inertia_+30pct', 'true inertia 30% above the model', inertia_scale=1.3),
    ]
    for name in airframe_names():
        out.append(_airframe(f'airframe_{name}', f'{name}: additive moment fault of 10% of '
                             'the authority from 5 s, wave reference', name))
    out.append(_airframe('rotor_loss_30', f'{LAG_AIRFRAME} rigid body: rotor 1 loses 30% of '
                         'its thrust at 5 s', LAG_AIRFRAME, fault=False,
                         rotor_loss=[0.3, 0.0, 0.0, 0.0]))
    return out


def airframe_names():
    """Return the names of the airframes shipped in ``config/airframes``."""
    from ..params.scenario import config_dir

    folder = os.path.join(config_dir(), 'airframes')
    return sorted(f[:-5] for f in os.listdir(folder) if f.endswith('.yaml'))


@functools.lru_cache(maxsize=32)
def _scenario(airframe, motor_scale=1.0):
    from ..params.scenario import load

    return load('airframe', {'rotor.time_constant_scale': motor_scale}, airframe=airframe)


def _setting(case):
    """Return (model, airframe, reference, command limit, dtdo options) of a case."""
    if case.airframe is None:
        return QuadModel(), None, None, COMMAND_LIMIT, {}
    from ..sim.build import reference

    s = _scenario(case.airframe, case.motor_scale)
    options = {'lag_compensation': s.gains.lag_compensation}
    if s.model.motor_time_constant > 0.0:  # the airframe file's own gains (ROS configuration)
        options['default'] = {'a1': s.gains.a1[0], 'zeta': s.gains.zeta[0],
                              'observer_bandwidth': s.gains.observer_bandwidth}
    return (s.model, s.airframe, reference(s.reference), np.asarray(s.gains.command_limit),
            options)


def _gains_for(name, gains, options):
    if not controller_kind(name).startswith('dtdo'):
        return dict(gains)
    out = dict(gains)
    if name in EXTRA and 'default' in options:
        out.update(options['default'])
    if 'lag_compensation' in options:
        out['lag_compensation'] = options['lag_compensation']
    return out


def evaluate(name, gains, case, seed=0, history=False, n=None):
    """
    Simulate controller ``name`` with per-run ``gains`` (arrays) on ``case``.

    ``case`` is a :class:`Case` (repeated ``n`` times, one run per candidate)
    or, for the Monte Carlo, plain :class:`Conditions` on the paper's model.
    """
    if isinstance(case, Conditions):
        case = Case('draws', '', case)
    cond = case.cond if n is None else Conditions.concat([case.cond] * n)
    model, airframe, ref, limit, options = _setting(case)
    ctrl = make(controller_kind(name), model, _gains_for(name, gains, options), limit)
    return simulate_batch(ctrl, model, cond, case.duration, reference=ref,
                          command_limit=limit, seed=seed, history=history, airframe=airframe)


def draw_candidates(space, n, rng, center=None, spread=0.3):
    """Draw ``n`` gain sets in ``space``: uniform (log or lin), or around ``center``."""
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


def feasible(name, gains, cases=None):
    """Screen DTDO candidates with the linear analysis on the training conditions."""
    n = len(next(iter(gains.values())))
    if not controller_kind(name).startswith('dtdo'):
        return np.ones(n, dtype=bool)
    from ..core.controller import DtdoGains
    from ..analysis.stability import analyze

    checks = [(QuadModel(), 1.0, 0.0, None, 1.0)]
    for case in cases or ():
        if case.airframe is None:
            checks.append((QuadModel(), float(case.cond.inertia_scale[0]),
                           float(case.cond.delay[0]), None, 1.0))
        else:
            s = _scenario(case.airframe)
            checks.append((s.model, 1.0, 0.0, s.model.motor_time_constant * case.motor_scale,
                           s.gains.lag_compensation))
    ok = np.zeros(n, dtype=bool)
    for i in range(n):
        ok[i] = True
        for model, scale, delay, tau, kappa in checks:
            g = DtdoGains(a1=(gains['a1'][i],) * 3, zeta=(gains['zeta'][i],) * 3,
                          use_observer=name != 'dtdo_none', discretization='zoh',
                          lag_compensation=kappa,
                          observer_bandwidth=float(gains.get('observer_bandwidth',
                                                             [0.0] * n)[i]))
            if not analyze(model, g, 'zoh', delay, scale, tau).spectral_radius < 1.0:
                ok[i] = False
                break
    return ok


def _grouped(name, gains, cases, seed, n):
    """
    Yield ``(case, figures)`` for every case, simulating cases that share a plant together.

    Cases on the same plant, duration and reference run in one batch of
    ``n`` runs each (one per candidate); ``figures`` holds that case's rows.
    """
    groups = {}
    for case in cases:
        groups.setdefault((case.airframe, case.motor_scale, case.duration), []).append(case)
    for members in groups.values():
        first = members[0]
        cond = Conditions.concat([c.cond for c in members for _ in range(n)])
        per_run = {k: np.tile(np.asarray(v, dtype=float), len(members))
                   for k, v in gains.items()}
        res = evaluate(name, per_run, Case(first.name, '', cond, first.airframe,
                                           first.motor_scale, first.duration), seed=seed)
        for i, case in enumerate(members):
            rows = slice(i * n, (i + 1) * n)
            yield case, {k: getattr(res, k)[rows] for k in (
                'rms_pre', 'rms_post', 'peak_post', 'recovery_time', 'peak_command',
                'diverged', 'saturated_fraction')}


def score_candidates(name, gains, cases, seed=1, allow_saturation=False):
    """
    Return the robust objective per candidate: the worst mean-axis RMS over ``cases``.

    Infinite for a candidate that diverges in any case, or that saturates there:
    sits at the command limit for more than :data:`SATURATION_BUDGET` of the
    periods (a reference start may touch the limit; flying on it is rejected),
    unless ``allow_saturation``.
    """
    n = len(next(iter(gains.values())))
    score = np.zeros(n)
    for case, res in _grouped(name, gains, cases, seed, n):
        bad = res['diverged'] | (~allow_saturation
                                 & (res['saturated_fraction'] > SATURATION_BUDGET))
        score = np.maximum(score, np.where(bad, math.inf, res['rms_pre'].mean(axis=1)))
    return score


CONSTANT_FAULT = (6.0, -6.0, 6.0)   # control units: 20% of the authority on every axis
FAULT_HOLD = (0.1, -0.1, 0.05)      # rad: the attitude held against it


def constant_fault_run(name, gains, within=3.0):
    """
    Simulate the constant-fault check of :func:`rejects_constant_fault`; return the result.

    The paper's model holds :data:`FAULT_HOLD`; :data:`CONSTANT_FAULT` steps in at
    1 s, with no disturbance or noise; the run lasts ``within`` + 2 s, with history.
    """
    from ..sim.references import HoldReference

    n = len(next(iter(gains.values())))
    model = QuadModel()
    cond = Conditions.nominal(n, fault_onset=1.0, fault_type=ADDITIVE,
                              fault_magnitude=[CONSTANT_FAULT] * n, fault_time_constant=0.0,
                              disturbance_amplitude=0.0)
    ctrl = make(controller_kind(name), model, dict(gains), COMMAND_LIMIT)
    return simulate_batch(ctrl, model, cond, 1.0 + within + 1.0,
                          reference=HoldReference(FAULT_HOLD), command_limit=COMMAND_LIMIT,
                          history=True)


def rejects_constant_fault(name, gains, within=3.0, bound=1e-4):
    """
    Tell per candidate whether it rejects a constant additive fault within its authority.

    A candidate of :func:`constant_fault_run` passes when it stays bounded and off
    the limit and its error is below ``bound`` (rad) on every axis from ``within``
    seconds after the step on (the benchmark's admissibility rule: a controller
    that cannot hold attitude against a constant moment is not flown).
    """
    res = constant_fault_run(name, gains, within)
    t, e = res.history['t'], np.abs(res.history['error'])
    late = e[t >= 1.0 + within].max(axis=(0, 2))
    return ~res.diverged & (np.max(res.peak_command, axis=1) < COMMAND_LIMIT) & (late < bound)


def tune(name, seed=1, budget=BUDGET, cases=None):
    """
    Return ``(best gains, objective, evaluations, admissible)`` for ``name``.

    The objective is :func:`score_candidates` on the training set; a candidate
    must also pass :func:`rejects_constant_fault` (except ``dtdo_none``, which
    has no integral action by design: it is the observer's ablation). When no
    candidate is admissible (every one diverged or saturated somewhere), the
    best bounded one is returned with ``admissible`` False, so that the tables
    show what the controller does instead of a box centre.
    """
    cases = training_set() if cases is None else cases
    rng = np.random.default_rng(seed)
    best, best_score, evals = None, math.inf, 0
    fallback, fallback_score = None, math.inf
    for stage, n in enumerate(budget):
        center = best if best is not None else fallback
        gains = draw_candidates(SEARCH[name], n, rng, None if stage == 0 else center)
        ok = feasible(name, gains, cases)
        score, loose = np.full(n, math.inf), np.full(n, math.inf)
        if ok.any():
            sub = {k: v[ok] for k, v in gains.items()}
            holds = (np.ones(int(ok.sum()), dtype=bool) if name == 'dtdo_none'
                     else rejects_constant_fault(name, sub))
            score[ok] = np.where(holds, score_candidates(name, sub, cases, seed), math.inf)
            if not np.isfinite(score).any():
                loose[ok] = np.where(holds | ~holds.any(), score_candidates(
                    name, sub, cases, seed, allow_saturation=True), math.inf)
        evals += n
        i = int(np.argmin(score))
        if score[i] < best_score:
            best_score, best = float(score[i]), {k: float(v[i]) for k, v in gains.items()}
        j = int(np.argmin(loose))
        if loose[j] < fallback_score:
            fallback_score = float(loose[j])
            fallback = {k: float(v[j]) for k, v in gains.items()}
    if best is None:
        return fallback, fallback_score, evals, False
    return best, best_score, evals, True


@dataclass
class Row:
    """Figures of one controller on one scenario (post-event window, rad, s, control units)."""

    rms: float
    peak: float
    recovery: float
    peak_command: float
    diverged: bool


def _rows(name, gains, cases, seed, post=True):
    out = {}
    for case, res in _grouped(name, {k: np.array([v]) for k, v in gains.items()}, cases,
                              seed, 1):
        limit = np.asarray(_setting(case)[3])
        out[case.name] = {
            'rms': float(np.max((res['rms_post'] if post else res['rms_pre'])[0])),
            'peak': float(np.max(res['peak_post'][0])) if post else None,
            'recovery': float(res['recovery_time'][0]) if post else None,
            'peak_command': float(np.max(res['peak_command'][0] / limit)),
            'diverged': bool(res['diverged'][0]),
            'saturated_fraction': float(res['saturated_fraction'][0])}
    return out


def run(seed=1, budget=BUDGET):
    """Tune every controller on the training set, then run the training and test sets."""
    train, test = training_set(), test_set()
    tuned = {}
    for name in CONTROLLERS:
        gains, score, evals, admissible = tune(name, seed, budget, train)
        if gains is None:  # not one bounded candidate: the box centre, flagged
            gains = {k: float(math.sqrt(lo * hi) if kind == 'log' else 0.5 * (lo + hi))
                     for k, (lo, hi, kind) in SEARCH[name].items()}
        tuned[name] = {'gains': gains, 'objective': score, 'evaluations': evals,
                       'admissible': admissible}
    for name, (_, gains) in EXTRA.items():
        one = {k: np.array([v]) for k, v in gains.items()}
        score = float(score_candidates(name, one, train, seed)[0])
        if not rejects_constant_fault(name, one)[0]:
            score = math.inf
        tuned[name] = {'gains': dict(gains), 'evaluations': 0,
                       'admissible': math.isfinite(score),
                       'objective': score if math.isfinite(score) else float(
                           score_candidates(name, one, train, seed, allow_saturation=True)[0])}
    training = {n: _rows(n, tuned[n]['gains'], train, seed, post=False) for n in tuned}
    table = {n: _rows(n, tuned[n]['gains'], test, seed) for n in tuned}
    return {'protocol': {'command_limit': COMMAND_LIMIT, 'tuning_noise': TUNING_NOISE,
                         'tuning_duration': TUNING_DURATION, 'duration': DURATION,
                         'fault_time': FAULT_TIME, 'budget': list(budget), 'seed': seed,
                         'search': SEARCH, 'lag_airframe': LAG_AIRFRAME},
            'training_set': [[c.name, c.description] for c in train],
            'scenarios': [[c.name, c.description] for c in test],
            'tuned': tuned, 'training': training, 'table': table}


DTDO_VARIANTS = ('dtdo', 'dtdo_q', 'dtdo_default')
BASELINES = ('pid', 'indi', 'ladrc')


def _fault_scenarios(results):
    return [s for s, _ in results['scenarios']
            if s in FAULT_SCENARIOS or s.startswith('airframe_')]


def best_variant(results):
    """
    Return the DTDO variant with the lowest geometric-mean RMS over the fault scenarios.

    Only admissible variants (tuned within the rules) compete, unless none is.
    """
    t = results['table']
    faults = _fault_scenarios(results)
    pool = [v for v in DTDO_VARIANTS if v in t and results['tuned'][v]['admissible']]

    def gm(name):
        return float(np.exp(np.mean([math.log(max(t[name][s]['rms'], 1e-12)) for s in faults])))

    return min(pool or [v for v in DTDO_VARIANTS if v in t], key=gm)


def goals(results):
    """Return the goal checks as ``[(text, met)]`` (the issue's benchmark targets)."""
    t = results['table']
    best = best_variant(results)
    out = []
    for s in _fault_scenarios(results):
        base = min(BASELINES, key=lambda b: t[b][s]['rms'])
        r = t[base][s]['rms'] / t[best][s]['rms']
        out.append((f'{s}: {best} RMS >= 2x lower than the best baseline ({base}): '
                    f'ratio {r:.2f}x', r >= 2.0))
    for s in NOISE_SCENARIOS:
        ref = min(t[n][s]['rms'] for n in BASELINES)
        r = t[best][s]['rms'] / ref
        out.append((f'{s}: {best} within 1.2x of the best baseline: {r:.2f}x', r <= 1.2))
    div = [s for s, row in t[best].items() if row['diverged']]
    out.append((f'no divergence of {best} in any test scenario' +
                (f' (diverged: {", ".join(div)})' if div else ''), not div))
    return out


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


def _names(results):
    return [n for n in (*CONTROLLERS, *EXTRA) if n in results['table']]


def render_markdown(results, plots=()):
    """Return BENCHMARKS.md text for ``results`` (deterministic: tests re-render it)."""
    p = results['protocol']
    names = _names(results)
    best = best_variant(results)
    lines = ['# Benchmarks: DTDO against the controllers people fly today', '',
             'Generated by `dtdo bench controllers` from `benchmarks/results.json`; do not edit',
             'by hand (a test re-renders this file from the results and compares).', '',
             '## Protocol', '',
             f'- Paper model: continuous plant (RK4, 1 ms), 10 ms control period, |U| <= '
             f'{p["command_limit"]:g} control units per axis for every controller, the '
             "paper's erf reference and d1/d2 disturbances. Airframes: each file of "
             '`config/airframes/` (rigid body where the file says so, motor lag, mixer), its '
             'own command limit and the airframe scenario (0.2 rad waves, yaw erf to 0.5 rad).',
             f'- Same tuning budget for every controller: {sum(p["budget"])} candidate gain '
             f'sets ({p["budget"][0]} seeded random draws in its own box, then '
             f'{p["budget"][1]} around the best). Objective: the worst, over the training '
             'set, of the mean RMS tracking error over the axes. A candidate that diverges '
             'or saturates (sits at the command limit for more than '
             f'{100 * SATURATION_BUDGET:g}% of the periods) in any training scenario is '
             'rejected; DTDO '
             'candidates are screened by the linear analysis on the training conditions '
             'first. Every candidate (but `dtdo_none`, the ablation without integral action) '
             'must also reject a constant additive fault of 20% of the authority, holding '
             '(0.1, -0.1, 0.05) rad: error below 1e-4 rad on every axis 3 s after the step. '
             'The test set is never seen in tuning.',
             '- Baselines as their real implementations have them: PID with PX4\'s per-axis '
             'integrator limit as a fraction of the axis authority (tuned, PX4 default 0.3) '
             'and anti-windup; LADRC with Gao\'s observer bandwidth omega_o = k omega_c, k in '
             '[3, 10]; INDI with the actuator model (the airframe\'s motor lag) in the input '
             'feedback (Smeur et al. 2016).',
             '- DTDO variants: `dtdo` (the paper\'s exact estimate), `dtdo_q` (with the '
             '`observer.bandwidth` Q-filter, tuned), `dtdo_none` (no observer), '
             '`dtdo_default` (not tuned: a1 = zeta = '
             f'{D.NODE_A1[0]:g}, the `gains: manual` node values, on the paper\'s model; on '
             'each lagging airframe the `gains: auto` design from the file\'s physics, as '
             'the node flies it). On lagging airframes every '
             'DTDO variant uses that design\'s `lag_compensation`.',
             f'- Test figures over t >= the event ({p["fault_time"]:g} s on the paper model, '
             '5 s on airframes): RMS and peak of the worst axis (rad), recovery time (s until '
             'the error stays within 1 mrad), peak |U| as a fraction of the limit, diverged '
             '(state beyond 1e3). Ratios are the controller\'s RMS over the best DTDO '
             f'variant\'s (`{best}`, the lowest geometric mean over the fault scenarios).',
             '', '## Tuned gains', '',
             '| controller | gains | training objective (rad) | admissible | evaluations |',
             '|---|---|---|---|---|']
    for n in names:
        tu = results['tuned'][n]
        g = ', '.join(f'{k}={v:.4g}' for k, v in sorted(tu['gains'].items()))
        lines.append(f'| {n} | {g} | {_fmt(tu["objective"], "rms")} | '
                     f'{"yes" if tu["admissible"] else "no"} | '
                     f'{tu["evaluations"]} |')
    lines += ['', 'A controller marked not admissible had no candidate that kept every rule '
              '(off the command limit in every training scenario, and the constant fault '
              'rejected); it is shown with its best bounded candidate, the rules on the limit '
              'waived (a figure taken on the limit moves by a few percent with the size of the '
              'tuning batch: such runs are chaotic in the last bits).',
              '', '## Training set (seen in tuning): whole-run RMS, worst axis (rad), and the '
              'fraction of periods at the command limit', '',
              '| controller | ' + ' | '.join(s for s, _ in results['training_set']) + ' |',
              '|---|' + '---|' * len(results['training_set'])]
    for n in names:
        row = results['training'][n]
        lines.append(f'| {n} | ' + ' | '.join(
            ('diverged' if row[s]['diverged'] else
             f'{_fmt(row[s]["rms"], "rms")} ({100 * row[s]["saturated_fraction"]:.0f}%)')
            for s, _ in results['training_set']) + ' |')
    lines += ['', 'Training scenarios: ' + '; '.join(f'`{s}`: {d}'
                                                     for s, d in results['training_set']) + '.',
              '', '## Test set (held out)', '']
    for scen, desc in results['scenarios']:
        lines += [f'### {scen}: {desc}', '',
                  f'| controller | RMS (rad) | x {best} | peak (rad) | recovery (s) | '
                  'peak U / limit | diverged |', '|---|---|---|---|---|---|---|']
        d = results['table'][best][scen]['rms']
        for n in names:
            row = results['table'][n][scen]
            ratio = row['rms'] / d if d and math.isfinite(row['rms']) else math.inf
            lines.append(f'| {n} | {_fmt(row["rms"], "rms")} | {ratio:.2f} | '
                         f'{_fmt(row["peak"], "peak")} | {_fmt(row["recovery"], "recovery")} | '
                         f'{_fmt(row["peak_command"], "peak_command")} | '
                         f'{_fmt(row["diverged"], "diverged")} |')
        lines.append('')
    lines += ['## Goals (measured, met or not)', '']
    lines += [f'- {"met" if ok else "NOT met"}: {text}' for text, ok in goals(results)]
    t = results['table']
    faults = _fault_scenarios(results)
    variants = [v for v in DTDO_VARIANTS if v in t]
    lines += ['', 'Every DTDO variant against the best baseline on each scenario (best baseline '
              'RMS / variant RMS; the goal is >= 2 on faults, >= 1/1.2 on noise):', '',
              '| scenario | ' + ' | '.join(
                  f'{v}{"" if results["tuned"][v]["admissible"] else " (not admissible)"}'
                  for v in variants) + ' |', '|---|' + '---|' * len(variants)]
    for s in [*faults, *NOISE_SCENARIOS]:
        ref = min(t[b][s]['rms'] for b in BASELINES)
        lines.append(f'| {s} | ' + ' | '.join(
            'diverged' if t[v][s]['diverged'] else f'{ref / t[v][s]["rms"]:.2f}'
            for v in variants) + ' |')
    if 'twins' in results:
        from .twins import render
        lines += [''] + render(results['twins'])
    if plots:
        lines += ['', '## Plots', ''] + [f'![{os.path.basename(q)}]({q})' for q in plots]
    return '\n'.join(lines) + '\n'


def plots(results, folder, seed=1):
    """Write the comparison plots; return their paths relative to the repository."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    os.makedirs(folder, exist_ok=True)
    names = _names(results)
    scen = [s for s, _ in results['scenarios']]
    fig, ax = plt.subplots(figsize=(12, 4.8))
    width = 0.8 / len(names)
    for i, n in enumerate(names):
        vals = [min(results['table'][n][s]['rms'], 10.0) for s in scen]
        ax.bar(np.arange(len(scen)) + i * width, vals, width, label=n)
    ax.set_yscale('log')
    ax.set_xticks(np.arange(len(scen)) + 0.4)
    ax.set_xticklabels(scen, rotation=30, ha='right')
    ax.set_ylabel('post-event RMS, worst axis (rad)')
    ax.set_title('Held-out test set, robust-tuned controllers')
    ax.legend(ncol=4)
    ax.grid(alpha=0.3, axis='y')
    fig.tight_layout()
    bar = os.path.join(folder, 'rms_by_scenario.png')
    fig.savefig(bar, dpi=100)
    plt.close(fig)
    case = test_set()[0]
    fig, ax = plt.subplots(figsize=(9, 4))
    for n in names:
        g = {k: np.array([v]) for k, v in results['tuned'][n]['gains'].items()}
        res = evaluate(n, g, case, seed=seed, history=True)
        e = np.abs(res.history['error'][:, 0, :]).max(axis=1)
        ax.semilogy(res.history['t'], e + 1e-9, lw=0.9, label=n)
    ax.axvline(FAULT_TIME, color='0.5', ls=':')
    ax.set_xlabel('time (s)')
    ax.set_ylabel('|tracking error|, worst axis (rad)')
    ax.set_title("Paper fault scenario, continuous plant, robust-tuned controllers")
    ax.legend()
    ax.grid(alpha=0.3, which='both')
    fig.tight_layout()
    ts = os.path.join(folder, 'paper_fault_error.png')
    fig.savefig(ts, dpi=100)
    plt.close(fig)
    return [bar, ts]


def regenerate(root, seed=1, budget=BUDGET):
    """Run everything and write ``benchmarks/results.json``, the plots and BENCHMARKS.md."""
    from .twins import measure

    results = run(seed, budget)
    results['twins'] = measure()
    folder = os.path.join(root, 'benchmarks')
    os.makedirs(folder, exist_ok=True)
    _write_results(results, root, [os.path.relpath(q, root)
                                   for q in plots(results, folder, seed)])
    package = os.path.join(root, 'dtdo_attitude', 'bench')
    if os.path.isdir(package):  # the source tree: refresh the gains the CLI ships
        write_tuned_gains(results, os.path.join(package, TUNED_GAINS_FILE))
    return results


def _write_results(results, root, plot_paths):
    """Write ``benchmarks/results.json`` and render BENCHMARKS.md from it."""
    with open(os.path.join(root, 'benchmarks', 'results.json'), 'w', encoding='utf-8') as fh:
        json.dump(results, fh, indent=1, sort_keys=True)
    with open(os.path.join(root, 'BENCHMARKS.md'), 'w', encoding='utf-8') as fh:
        fh.write(render_markdown(results, plot_paths))


PLOTS = ('benchmarks/rms_by_scenario.png', 'benchmarks/paper_fault_error.png')


def record_twins(root, repeats=2000):
    """Time the kernels kept twice into the recorded results; re-render BENCHMARKS.md."""
    from .twins import measure

    with open(os.path.join(root, 'benchmarks', 'results.json'), encoding='utf-8') as fh:
        results = json.load(fh)
    results['twins'] = measure(repeats)
    _write_results(results, root, list(PLOTS))
    return results['twins']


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


def observer_tradeoff(bandwidths=(0.0, 40.0, 20.0, 10.0, 5.0, 2.0), a1=D.NODE_A1[0],
                      zeta=D.NODE_ZETA[0], seed=1):
    """
    Return the Q-filter trade-off rows: noise against fault tracking, per bandwidth (Hz).

    Each row: the post-event RMS (worst axis, rad) at 1 mrad / 10 mrad/s noise
    without a fault, and on the paper's fault without noise (both 30 s, event
    at 10 s, continuous plant, |U| <= 30), the spectral radius and the delay
    margin (T0) by the linear analysis, for the node's gains by default.
    """
    from ..core.controller import DtdoGains
    from ..analysis.stability import analyze, delay_margin
    from .baselines import BatchDtdo

    model = QuadModel()
    cond = Conditions.concat([
        Conditions.nominal(1, fault_onset=FAULT_TIME, noise_angle=1e-3, noise_rate=1e-2),
        Conditions.nominal(1, fault_onset=FAULT_TIME, fault_type=ADDITIVE,
                           fault_magnitude=[[5.0, 5.0, 5.0]])])
    rows = []
    for bw in bandwidths:
        g = DtdoGains(a1=(a1,) * 3, zeta=(zeta,) * 3, discretization='zoh',
                      observer_bandwidth=bw)
        res = simulate_batch(BatchDtdo(model, a1, zeta, observer_bandwidth=bw), model, cond,
                             DURATION, command_limit=COMMAND_LIMIT, seed=seed)
        rows.append({'observer_bandwidth_hz': bw, 'noise_1mrad_rms': float(res.rms_post[0].max()),
                     'paper_fault_rms': float(res.rms_post[1].max()),
                     'paper_fault_peak': float(res.peak_post[1].max()),
                     'spectral_radius': analyze(model, g, 'zoh').spectral_radius,
                     'delay_margin_t0': delay_margin(model, g, 'zoh')})
    return rows
