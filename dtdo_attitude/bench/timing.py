"""
``dtdo bench timing``: every airframe on the Imu streams real stacks deliver, through the tick.

Each shipped lagging airframe flies the airframe scenario (0.2 rad waves, yaw erf,
10% moment fault at 5 s) through :func:`~dtdo_attitude.bench.liveloop.fly`: the
node's own :class:`~dtdo_attitude.live.control_loop.ControlLoop` against the
rigid body, its Imu at 1000, 250, 100 and 50 Hz, each clean, with a jitter of
one Imu period, with 5% of the samples dropped, and in bursts of 5; the tick's
grid offset from the Imu's. The controller is the node's as shipped: the
airframe file's physics over the node's defaults, ``model.input_delay``
:data:`~dtdo_attitude.core.defaults.NODE_INPUT_DELAY` (3 ms, what a command takes
to act in a ROS loop on one machine) and ``gains: auto`` designed for it
(``design.imu_rate`` left at its default); each command acts that 3 ms after
its tick (:data:`TRANSPORT`). ``state_timeout`` is four delivery intervals
(:func:`options`). The figures come from the plant's truth: the RMS from 1 s
after the fault's onset (the fault settled, as ``test/test_airframes.py`` takes
it) and the peak from the onset on (the transient). Then the model's motor time
constant at 0.5x and 2x the plant's (the design from the wrong value), at 1 kHz
and 100 Hz.

The results go to ``benchmarks/timing.json`` and ``docs/timing.md``
(:func:`render`, re-rendered and re-simulated by ``test/test_timing.py``).
"""

import time

from . import write_figures
from ..core import defaults as D
from ..live.control_loop import LoopOptions
from ..sim.sensor import TimingSpec

RATES = (1000.0, 250.0, 100.0, 50.0)
CONDITIONS = ('clean', 'jitter', 'drops', 'bursts')
AIRFRAMES = ('crazyflie', 'hummingbird', 'px4_sih')
LAG_RATIOS = (0.5, 2.0)
SETTLE = 1.0  # s after the fault onset: the RMS is of the flight with the fault, settled
TRANSPORT = D.NODE_INPUT_DELAY  # s from a tick to its command acting: the node's model of it
LAG_GOAL = 3.0  # the model's motor constant wrong: within this factor of the matched figure
GOALS = {'fast': (1e-3, 2e-3), 'slow': (3e-3, 3e-3)}  # roll/pitch, yaw (rad): >= / < 100 Hz


def timing(rate, condition):
    """Return the :class:`TimingSpec` of ``condition`` at ``rate`` Hz."""
    return {'clean': TimingSpec(rate=rate),
            'jitter': TimingSpec(rate=rate, jitter=1.0 / rate),
            'drops': TimingSpec(rate=rate, drop=0.05),
            'bursts': TimingSpec(rate=rate, burst=5)}[condition]


def options(spec):
    """
    Return the node options for a stream: ``state_timeout`` four delivery intervals, >= 50 ms.

    The default (50 ms) zeroes the torque when no sample has come for 50 ms: right
    for a 1 kHz Imu, and what a user raises for a stack that delivers every 100 ms
    (bursts of 5 at 50 Hz); the bench sets it as such a user would.
    """
    interval = spec.burst / spec.rate
    return LoopOptions(state_timeout=max(LoopOptions().state_timeout, 4.0 * interval))


def scenario(airframe, lag_ratio=1.0):
    """
    Return the airframe scenario with the node's model; its motor time constant ``lag_ratio`` x.

    The node's defaults where they differ from the paper's
    (:data:`~dtdo_attitude.params.nodes.CONTROLLER_NODE_DEFAULTS`: its 3 ms
    ``model.input_delay``, where the scenario file has the paper's 0): the design
    is the one ``ros2 run dtdo_attitude controller`` flies with the airframe file
    (on the crazyflie a 4 Hz Q-filter, where a 0 ms model gives 2 Hz).
    """
    from ..params.nodes import CONTROLLER_NODE_DEFAULTS
    from ..params.scenario import load, load_airframe

    node = dict(CONTROLLER_NODE_DEFAULTS)
    if lag_ratio == 1.0:
        return load('airframe', node, airframe)
    tau = load_airframe(airframe)['model.motor_time_constant']
    return load('airframe', {**node, 'model.motor_time_constant': tau * lag_ratio,
                             'rotor.time_constant_scale': 1.0 / lag_ratio}, airframe)


def flight(airframe, rate, condition, lag_ratio=1.0, seed=0):
    """Fly one case; return ``{rms: [3], peak: [3], diverged, samples_per_tick}`` (rad)."""
    from .liveloop import fly

    s = scenario(airframe, lag_ratio)
    spec = timing(rate, condition)
    res = fly(s, spec, options(spec), seed=seed, transport=TRANSPORT)
    ft = s.fault_time
    rms, peak = res.rms_after(ft + SETTLE), res.peak_after(ft)
    return {'rms': [float(v) for v in rms], 'peak': [float(v) for v in peak],
            'diverged': bool(res.diverged),
            'samples_per_tick': float(res.samples.mean()) if len(res.samples) else 0.0}


def cases():
    """Return every ``(airframe, rate, condition, lag_ratio)`` the benchmark flies."""
    out = [(a, r, c, 1.0) for a in AIRFRAMES for r in RATES for c in CONDITIONS]
    out += [(a, r, 'clean', k) for a in AIRFRAMES for r in (1000.0, 100.0) for k in LAG_RATIOS]
    return out


def key(airframe, rate, condition, lag_ratio=1.0):
    """Return the results key of a case."""
    return f'{airframe}/{rate:g}/{condition}/{lag_ratio:g}'


def _flight(args):
    return flight(*args[:4], seed=args[4])


def run(seed=0, workers=2):
    """Fly every case (``workers`` processes); return the results dict and the seconds taken."""
    from concurrent.futures import ProcessPoolExecutor

    t0 = time.perf_counter()
    todo = cases()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        rows = list(pool.map(_flight, [(*c, seed) for c in todo]))
    table = {key(*c): row for c, row in zip(todo, rows)}
    return {'seed': seed, 'rates': list(RATES), 'conditions': list(CONDITIONS),
            'airframes': list(AIRFRAMES), 'lag_ratios': list(LAG_RATIOS), 'table': table,
            'seconds': round(time.perf_counter() - t0, 1)}


def goal_of(rate):
    """Return the (roll/pitch, yaw) RMS bounds (rad) the issue sets at ``rate``."""
    return GOALS['fast' if rate >= 100.0 else 'slow']


def met(row, rate):
    """Tell whether a flight meets the goal at its rate."""
    rp, yaw = goal_of(rate)
    return (not row['diverged'] and max(row['rms'][:2]) <= rp and row['rms'][2] <= yaw)


def _fmt(row):
    if row['diverged']:
        return 'diverged'
    return ' / '.join(f'{v:.2g}' for v in row['rms'])


def render(results, command='dtdo bench timing'):
    """Return docs/timing.md for ``results`` (deterministic: a test re-renders it)."""
    t = results['table']
    lines = ['# Sensor timing: every airframe on the Imu streams real stacks deliver', '',
             f'Generated by `{command}` from `benchmarks/timing.json` (seed '
             f'{results["seed"]}); do not edit by hand.', '',
             'The node\'s own tick (`ControlLoop`, through `bench/liveloop.py`) flies the '
             'rigid body of each airframe file in the airframe scenario (0.2 rad waves, yaw '
             'erf to 0.5 rad, a 10% moment fault at 5 s), with the controller the node ships '
             '(the file\'s physics over the node\'s defaults: `model.input_delay` '
             f'{1e3 * TRANSPORT:g} ms, `gains: auto` designed for it, `design.imu_rate` at its '
             f'default), each command acting {1e3 * TRANSPORT:g} ms after its tick, '
             '`state_timeout` four delivery intervals (at least its default 50 ms: a stack '
             'that delivers every 100 ms needs it raised). '
             'The Imu is asynchronous with the tick; jitter is one Imu period; drops are 5% '
             'of the samples; bursts deliver 5 samples at once. Figures from the plant\'s '
             'truth: RMS roll / pitch / yaw (rad) from 1 s after the fault\'s onset (the '
             'fault settled), and below each table the worst peak from the onset on (the '
             'transient). Goal: <= 1e-3 roll and pitch and <= 2e-3 yaw at >= 100 Hz; no '
             'divergence and <= 3e-3 at 50 Hz.', '']
    for a in results['airframes']:
        lines += [f'## {a}', '', '| Imu | ' + ' | '.join(results['conditions']) + ' |',
                  '|---|' + '---|' * len(results['conditions'])]
        for r in results['rates']:
            cells = []
            for c in results['conditions']:
                row = t[key(a, r, c)]
                cells.append(_fmt(row) + ('' if met(row, r) else ' (goal not met)'))
            lines.append(f'| {r:g} Hz | ' + ' | '.join(cells) + ' |')
        peaks = [max(t[key(a, r, c)]['peak']) for r in results['rates']
                 for c in results['conditions'] if not t[key(a, r, c)]['diverged']]
        lines += ['', f'Transient: the worst peak error from the onset on, {max(peaks):.2g} rad '
                  f'(the best case {min(peaks):.2g}).' if peaks else '', '']
    lines += ['## The model\'s motor time constant wrong', '',
              'The design from a motor time constant 0.5x or 2x the plant\'s (clean Imu); '
              'goal: stable and within 3x of the matched figure (worst axis).', '',
              '| airframe | Imu | matched | x0.5 | ratio | x2 | ratio |',
              '|---|---|---|---|---|---|---|']
    for a in results['airframes']:
        for r in (1000.0, 100.0):
            base = t[key(a, r, 'clean')]
            cells = [_fmt(base)]
            for k in results['lag_ratios']:
                row = t[key(a, r, 'clean', k)]
                ratio = lag_ratio(base, row)
                cells += [_fmt(row), f'{ratio:.1f}' + ('' if ratio <= LAG_GOAL else
                                                       ' (goal not met)')]
            lines.append(f'| {a} | {r:g} Hz | ' + ' | '.join(cells) + ' |')
    lines += ['', summary_line(results), '', lag_line(results), '',
              'Bursts of 5 leave the tick 50-100 ms on predictions alone. There the '
              'controller must know what the rotors deliver together: each axis at its own '
              'limit at once is more than four rotors give, and a command recorded as flown '
              'that was not carried the crazyflie off (1.6 rad at 50 Hz, 3.6e-3 at 100 Hz) and '
              'px4_sih to 2.4e-2 at 50 Hz. With the mixer known (`core/mixer.py`, from the '
              'rotor constants) the misses were 1.3x, 1.6x and 1.1x the goal. Each sample of '
              'a burst now reaches the DTDO at its own stamp (`ControlLoop`: those at least '
              'a period apart), not the newest alone over the whole gap: the fault estimate '
              'is then that of the last 20 ms, not the mean of the last 100, and at 50 Hz the '
              'crazyflie went from 4.6e-3 to 3.5e-3 rad (peak 0.26 to 0.2) and px4_sih from '
              '3.4e-3 to 2.0e-3.', '',
              'Until 2026-12-24 this bench flew the scenario file\'s model, without the '
              'node\'s 3 ms input delay (the paper\'s 0), and commands acting 0.5 ms after '
              'the tick. For that model the design gives the crazyflie a 2 Hz Q-filter '
              '(a 4 Hz one is 0.989 in the worst corner of its box, above the 0.98 it '
              'allows); the node, with its 3 ms, flies 4 Hz (`dtdo design --airframe '
              'crazyflie`). The slower estimate lagged the fault\'s ramp (first-order, '
              '0.2 s), and the crazyflie missed both bursts goals: 1.3e-3 rad at 100 Hz, '
              '3.5e-3 at 50 Hz. The hummingbird\'s Q-filter went from 4 to 8 Hz; '
              'px4_sih\'s design is the same, its roll at 1 kHz 8.9e-5 (6.4e-5 before). '
              'With the motor constant 2x the plant\'s the crazyflie flies as before '
              '(8.4e-4 at 1 kHz, was 7.5e-4): the ratio is over 3x because the matched '
              'figure halved.', '',
              'Since 2026-12-24 the design\'s Q-filter grid has 3 Hz (between 2 and 4) and '
              'its spectral radius limit is 0.975 (0.98). For that 2x model 3 Hz is as robust '
              'as 2 Hz and flies 5.1e-4 (2.3x). With 3 Hz and the old limit, px4_sih took '
              'a1 = -0.8 at 3 Hz (0.977 in the box), and its 50 Hz bursts went from 1.4e-3 '
              'to 1.0e-2 rad: such a stream is outside the box (samples up to 100 ms old). '
              'At 0.975 px4_sih keeps a1 = -0.85 at 4 Hz; the hummingbird flies a1 = -0.75 '
              'at 4 Hz instead of -0.8 at 8 Hz, 8.2e-5 where it flew 7.0e-5.', '']
    return '\n'.join(lines)


def lag_ratio(matched, row):
    """Return the worst axis of ``row`` over that of the ``matched`` flight (inf if lost)."""
    if row['diverged'] or matched['diverged']:
        return float('inf')
    return max(row['rms']) / max(matched['rms'])


def lag_line(results):
    """Return one sentence: how many wrong-motor-constant flights are within the goal's factor."""
    t = results['table']
    rows = [(a, r, k) for a in results['airframes'] for r in (1000.0, 100.0)
            for k in results['lag_ratios']]
    ratios = {c: lag_ratio(t[key(c[0], c[1], 'clean')], t[key(*c[:2], 'clean', c[2])])
              for c in rows}
    missed = [f'{a} x{k:g} at {r:g} Hz ({ratios[(a, r, k)]:.1f}x)' for a, r, k in rows
              if ratios[(a, r, k)] > LAG_GOAL]
    return (f'The model\'s motor time constant wrong: {len(rows) - len(missed)} of {len(rows)} '
            f'flights within {LAG_GOAL:g}x of the matched figure'
            + ('.' if not missed else '; not: ' + ', '.join(missed) + '.'))


def summary_line(results):
    """Return one sentence: how many cases meet the goal, and which do not."""
    t = results['table']
    timed = [c for c in cases() if c[3] == 1.0]
    missed = [key(*c) for c in timed if not met(t[key(*c)], c[1])]
    return (f'{len(timed) - len(missed)} of {len(timed)} timing cases meet the goal'
            + ('.' if not missed else '; not met: ' + ', '.join(f'`{m}`' for m in missed) + '.'))


def readme_table(results):
    """
    Return the README's short table: per airframe and Imu rate, the worst case of each kind.

    A cell is the largest roll/pitch RMS / the largest yaw RMS (rad): over clean,
    jitter and drops on the airframe's first row, in bursts of 5 on its second
    (``diverged`` if the vehicle was lost).
    """
    t = results['table']
    lines = ['| airframe, Imu | ' + ' | '.join(f'{r:g} Hz' for r in results['rates']) + ' |',
             '|---|' + '---|' * len(results['rates'])]
    groups = (('clean, jitter, drops', [c for c in results['conditions'] if c != 'bursts']),
              ('bursts of 5', ['bursts']))
    for a in results['airframes']:
        for label, conditions in groups:
            cells = []
            for r in results['rates']:
                rows = [t[key(a, r, c)] for c in conditions]
                cells.append('diverged' if any(row['diverged'] for row in rows) else
                             f'{max(max(row["rms"][:2]) for row in rows):.1e} / '
                             f'{max(row["rms"][2] for row in rows):.1e}')
            lines.append(f'| {a}, {label} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def regenerate(root, seed=0):
    """Fly everything; write ``benchmarks/timing.json`` and ``docs/timing.md``."""
    results = run(seed)
    write_figures(root, 'timing', results, render(results), sort_keys=True)
    return results


__all__ = ['cases', 'flight', 'lag_line', 'lag_ratio', 'readme_table', 'regenerate', 'render',
           'run', 'timing']
