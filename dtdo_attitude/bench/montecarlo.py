"""
Monte Carlo over fault, noise, delay and inertia draws; local process pool or Dask.

Runs are drawn from one seed up front (:func:`draw`), cut into batches, and
each batch is simulated vectorized (:func:`~dtdo_attitude.batch.simulate_batch`)
with counter-based sensor noise keyed by each run's index. The result
therefore depends only on the seed, not on the batch size or where the batches ran: a local
``ProcessPoolExecutor`` (default) or a Dask distributed cluster
(``scheduler='tcp://host:8786'`` or a ``distributed.Client``).

With ``airframe`` the draws fly that airframe (the rigid-body plant where its
file says so), their fault and step sizes scaled to its command limit.
Success rates carry Wilson 95% intervals, and draws that no attitude
controller can survive (an axis whose actuator is stuck has no authority
left) are counted apart instead of being mixed into the rate.
"""

import math
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ..sim.batch import ADDITIVE, LOSS, NONE, STUCK, Conditions
from . import wilson
from .benchmark import (COMMAND_LIMIT, CONTROLLERS, CRAZYFLIE_IMU, EXTRA, PX4_ODOMETRY, TICK,
                        TICKED, Case, bmi088_noise, evaluate, feasible, imu_stream)
from ..core import defaults as D

SUCCESS_RMS = 1e-2  # rad: a run succeeds if it stays bounded with post-fault RMS below this
_NODE = {'a1': D.NODE_A1[0], 'zeta': D.NODE_ZETA[0]}
DEFAULT_GAINS = {'dtdo': _NODE, 'dtdo_q': {**_NODE, 'observer_bandwidth': 10.0},
                 'dtdo_none': _NODE, 'pid': {}, 'indi': {}, 'ladrc': {},
                 **{k: g for k, (_, g) in EXTRA.items()}}
NAMES = (*CONTROLLERS, *EXTRA)
# The Imu streams of the sensor draws (the benchmark's): PX4's odometry and a 250 Hz Imu.
STREAMS = {'px4_odometry_100hz': PX4_ODOMETRY, 'imu_250hz': CRAZYFLIE_IMU}
SENSOR_BATCH = 50  # runs per realization of an Imu stream (its timing is one per batch)
# Hz: the shipped design's Q-filter and faster ones, flown over the sensor draws (the rest of
# the design kept) beside their spectral radius over the design's box (analysis.design).
SWEEP_BANDWIDTHS = (4.0, 8.0, 16.0)
_KINDS = {ADDITIVE: 'additive', LOSS: 'loss', NONE: 'step'}  # the survivable draws' kinds
_AXES = ('roll', 'pitch', 'yaw')


def draw(runs, seed=0, command_limit=COMMAND_LIMIT):
    """
    Return :class:`Conditions` for ``runs`` random scenarios (seeded).

    Additive faults, stuck values and torque steps are drawn for the paper
    model's limit of 30 control units and scaled to ``command_limit`` (per
    axis), so an airframe sees the same fractions of its authority.
    """
    rng = np.random.default_rng(seed)
    n = int(runs)
    scale = np.broadcast_to(np.asarray(command_limit, dtype=float), (3,)) / COMMAND_LIMIT
    kinds = rng.choice([ADDITIVE, LOSS, STUCK, NONE], size=n, p=[0.4, 0.3, 0.1, 0.2])
    axis = rng.integers(0, 3, n)
    axes = np.zeros((n, 3), dtype=bool)
    axes[np.arange(n), axis] = True
    mag = np.zeros((n, 3))
    size = np.select([kinds == ADDITIVE, kinds == LOSS, kinds == STUCK],
                     [rng.uniform(2.0, 10.0, n) * rng.choice([-1, 1], n),
                      rng.uniform(0.2, 0.8, n), rng.uniform(-5.0, 5.0, n)], 0.0)
    mag[np.arange(n), axis] = np.where(kinds == LOSS, size, size * scale[axis])
    step = np.zeros((n, 3))
    step[np.arange(n), axis] = np.where(kinds == NONE, rng.uniform(-0.3, 0.3, n)
                                        * COMMAND_LIMIT * scale[axis], 0.0)  # a torque step
    noise = rng.uniform(0.0, 1e-3, n)
    return Conditions.nominal(
        n, fault_type=kinds, fault_onset=rng.uniform(5.0, 15.0, n), fault_magnitude=mag,
        fault_axes=axes, fault_time_constant=rng.uniform(0.0, 1.0, n), step_torque=step,
        noise_angle=noise, noise_rate=10.0 * noise, delay=rng.uniform(0.0, 0.3, n),
        inertia_scale=rng.uniform(0.8, 1.2, n), run_id=np.arange(n))


def sensor_draw(runs, seed=0, command_limit=COMMAND_LIMIT):
    """
    Return (:class:`Conditions`, stream index per run): :func:`draw` through real Imu streams.

    Each run is measured through one of :data:`STREAMS` (asynchronous, jittered, lossy),
    with the BMI088's gyro noise at that stream's rate (:func:`bmi088_noise`) times a
    factor drawn in [0.5, 2] (part to part, vibration) in place of :func:`draw`'s white
    noise. The fault, delay and inertia draws are :func:`draw`'s for the same seed.
    """
    cond = draw(runs, seed, command_limit)
    rng = np.random.default_rng([seed, 7919])
    stream = rng.integers(0, len(STREAMS), cond.n)
    rates = np.array([t['rate'] for t in STREAMS.values()])[stream]
    angle, rate = (np.array(v) for v in zip(*(bmi088_noise(r) for r in rates)))
    factor = rng.uniform(0.5, 2.0, cond.n)
    cond.noise_angle[:], cond.noise_rate[:] = angle * factor, rate * factor
    return cond, stream


def _sensor_jobs(cond, stream, seed):
    """Yield (run indices, Imu stream) per batch: one stream realization per batch."""
    rng = np.random.default_rng([seed, 104729])
    for k, timing in enumerate(STREAMS.values()):
        idx = np.flatnonzero(stream == k)
        for chunk in np.array_split(idx, max(1, math.ceil(len(idx) / SENSOR_BATCH))):
            if len(chunk):
                yield chunk, imu_stream(timing, int(rng.integers(2 ** 31)),
                                        float(rng.uniform(0.0, 1.0 / timing['rate'])))


def survivable(cond):
    """
    Tell per draw whether any attitude controller can survive it.

    A stuck actuator leaves its axis without authority (the torque on it is
    whatever the stuck value makes it), and so does a total loss of
    effectiveness or of a rotor: those draws are classified apart.
    """
    stuck = (cond.fault_type == STUCK) & np.any(cond.fault_axes, axis=1)
    lost = (cond.fault_type == LOSS) & np.any(cond.fault_axes & (cond.fault_magnitude >= 1.0),
                                              axis=1)
    rotor = np.any(cond.rotor_loss >= 1.0, axis=1)
    return ~(stuck | lost | rotor)


def _batch(args):
    """Worker: simulate one batch; return (index, worst-axis RMS, diverged)."""
    index, name, gains, cond, duration, seed, airframe, imu = args
    per_run = {k: np.full(cond.n, v) if np.ndim(v) == 0 else v for k, v in gains.items()}
    res = evaluate(name, per_run, Case('draws', '', cond, airframe, duration=duration,
                                       imu=imu), seed=seed)
    return index, res.rms_post.max(axis=1), res.diverged


def run(name, runs=1000, seed=0, gains=None, duration=20.0, batch_size=500, scheduler=None,
        workers=2, airframe=None, sensors=False):
    """
    Return per-run figures of controller ``name`` over ``runs`` draws.

    ``scheduler``: None for a local process pool of ``workers`` processes, a Dask
    scheduler address, or a ``distributed.Client``. ``airframe``: a shipped
    airframe name (config/airframes) to fly instead of the paper's model.
    ``sensors``: the draws of :func:`sensor_draw` (real Imu streams, BMI088 noise),
    in batches of :data:`SENSOR_BATCH` runs, each batch its own stream realization.
    """
    if name not in NAMES + TICKED:
        from ..core.exceptions import ParameterError
        raise ParameterError(f'controller: expected one of {", ".join(NAMES + TICKED)}, '
                             f'got {name!r}')
    limit = COMMAND_LIMIT
    if airframe is not None:
        from .benchmark import _scenario
        limit = _scenario(airframe).gains.command_limit  # validates the name, one message
    gains = DEFAULT_GAINS[name.removesuffix(TICK)] if gains is None else gains
    if sensors:
        cond, stream = sensor_draw(runs, seed, limit)
        parts = list(_sensor_jobs(cond, stream, seed))
    else:
        cond, stream = draw(runs, seed, limit), None
        parts = [(np.arange(s, min(s + batch_size, cond.n)), None)
                 for s in range(0, cond.n, batch_size)]
    jobs = [(i, name, gains, cond.take(idx), duration, seed, airframe, imu)
            for i, (idx, imu) in enumerate(parts)]
    t = time.perf_counter()
    if scheduler is None:
        if workers <= 1 or len(jobs) == 1:
            out = [_batch(j) for j in jobs]
        else:
            # 'spawn', not Linux's default 'fork': a fork of a process that has run rclpy
            # (DDS threads holding locks) can hang in the child.
            ctx = multiprocessing.get_context('spawn')
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                out = list(pool.map(_batch, jobs))
    else:
        from distributed import Client
        client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
        try:
            out = client.gather(client.map(_batch, jobs, pure=False))
        finally:
            if client is not scheduler:
                client.close()
    wall = time.perf_counter() - t
    rms, diverged = np.full(cond.n, np.nan), np.zeros(cond.n, dtype=bool)
    for i, r, d in out:  # back to the draws' order
        rms[parts[i][0]], diverged[parts[i][0]] = r, d
    steps = int(cond.n * round(duration / 0.01) * 10)
    return {'controller': name, 'rms_post': rms, 'diverged': diverged, 'conditions': cond,
            'wall_s': wall, 'integration_steps': steps, 'airframe': airframe,
            'streams': None if stream is None else [list(STREAMS)[k] for k in stream]}


def summary(result):
    """
    Return success rates (with Wilson 95% intervals) and error percentiles of a run.

    ``success_rate`` counts the survivable draws only (:func:`survivable`);
    the others are reported apart, with how many of them stayed bounded. Draws
    whose fault onset falls after the end of the run are left out of both.
    """
    rms, div = result['rms_post'], result['diverged']
    ok = (~div) & (rms < SUCCESS_RMS)
    # A draw whose fault comes after the end of the run (a short --duration) tested nothing.
    event = div | ~np.isnan(rms)
    cond = result['conditions']
    can = survivable(cond)
    alive, dead = can & event, ~can & event
    finite = rms[alive & np.isfinite(rms)]
    pct = {f'p{q}': float(np.percentile(finite, q)) if len(finite) else None
           for q in (50, 90, 99)}
    wins, trials = int(ok[alive].sum()), int(alive.sum())
    low, high = wilson(wins, trials)
    streams = result.get('streams')
    missed = alive & ~ok
    # Where the misses are: the draw's kind and the axis its fault or step acts on.
    axis = np.argmax(cond.fault_axes | (cond.step_torque != 0.0), axis=1)
    misses = {f'{kind} {ax}': int((missed & (cond.fault_type == code) & (axis == j)).sum())
              for code, kind in _KINDS.items() for j, ax in enumerate(_AXES)}
    by_stream = {}
    for name in ([] if streams is None else STREAMS):  # success per Imu stream
        on = alive & (np.asarray(streams) == name)
        k, n = int(ok[on].sum()), int(on.sum())
        by_stream[name] = {'survivable_runs': n, 'success_rate': k / n if n else None,
                           'success_interval_95': list(wilson(k, n))}
    return {'controller': result['controller'], 'airframe': result.get('airframe'),
            'runs': int(len(rms)), 'sensors': streams is not None, 'by_stream': by_stream,
            'survivable_runs': trials, 'misses': misses,
            'success_rate': wins / trials if trials else None,
            'success_interval_95': [low, high],
            'unsurvivable_runs': int(dead.sum()),
            'unsurvivable_bounded': int((~div[dead]).sum()),
            'no_event_in_window': int((~event).sum()),
            'success_rate_all_draws': float(ok[event].mean()) if event.any() else None,
            'diverged': int(div.sum()),
            'rms_post_worst_axis': pct, 'wall_s': round(result['wall_s'], 2),
            'integration_steps_per_s': float(result['integration_steps'] / result['wall_s'])}


def tune(name='dtdo', runs=64, budget=16, seed=0, duration=20.0):
    """
    Search gains over a draw of ``runs`` scenarios; return (best gains, median RMS).

    Every candidate runs on the same draws in one vectorized batch; DTDO
    candidates the linear analysis finds unstable are rejected before simulating.
    """
    from .benchmark import SEARCH, draw_candidates

    rng = np.random.default_rng(seed + 1)
    cand = draw_candidates(SEARCH[name], budget, rng)
    ok = feasible(name, cand)
    idx = np.flatnonzero(ok)
    if not len(idx):
        return None, math.inf
    base = draw(runs, seed)
    cond = Conditions.concat([base] * len(idx))
    gains = {k: np.repeat(v[idx], runs) for k, v in cand.items()}
    res = evaluate(name, gains, Case('draws', '', cond, duration=duration), seed=seed)
    worst = np.where(res.diverged, np.inf, res.rms_post.max(axis=1)).reshape(len(idx), runs)
    score = np.median(worst, axis=1)
    best = int(np.argmin(score))
    return {k: float(v[idx[best]]) for k, v in cand.items()}, float(score[best])


def regenerate(root, runs=1000, seed=0, workers=2, duration=20.0):
    """
    Fly every controller over the draws, then through real Imu streams; write the figures.

    Writes ``benchmarks/montecarlo.json`` and ``docs/montecarlo.md``; each controller
    flies the paper model's tuned gains (``bench/tuned_gains.json``): on the tick those
    tuned on the tick (``paper``), through the streams those tuned through PX4's odometry
    (``paper_stream``); ``dtdo_default`` the node's.
    """
    from . import write_figures
    from .benchmark import STREAM, tuned_gains

    out = {'runs': runs, 'seed': seed, 'duration': duration, 'rows': []}
    tick = tuned_gains('paper')
    for sensors in (False, True):
        gains = tuned_gains('paper' + (STREAM if sensors else ''))
        # Through the streams the baselines fly their tick-tuned gains too (``_tick``).
        for name in NAMES + (TICKED if sensors else ()):
            g = tick.get(name.removesuffix(TICK)) if name.endswith(TICK) else gains.get(name)
            res = run(name, runs, seed, g, duration, workers=workers, sensors=sensors)
            out['rows'].append(summary(res))
    out['bandwidth_sweep'] = bandwidth_sweep(runs, seed, duration, workers, out['rows'])
    write_figures(root, 'montecarlo', out, render(out))
    return out


def bandwidth_sweep(runs=1000, seed=0, duration=20.0, workers=2, rows=()):
    """
    Fly the node's design with each Q-filter of :data:`SWEEP_BANDWIDTHS` over the sensor draws.

    Each row has the success through the streams and the largest spectral radius over
    the design's own box (:func:`~dtdo_attitude.analysis.design.evaluate`; the design
    keeps it at or below :data:`~dtdo_attitude.analysis.design.LIMIT`). The shipped
    bandwidth's flight is ``dtdo_default``'s sensor row of ``rows`` where given.
    """
    from dataclasses import replace

    from ..analysis.design import LIMIT, evaluate as box_radius
    from .benchmark import paper_node_design

    model, d = paper_node_design()
    flown = next((r for r in rows if r['controller'] == 'dtdo_default' and r['sensors']), None)
    out = []
    for bw in SWEEP_BANDWIDTHS:
        g = replace(d.gains, observer_bandwidth=bw)
        shipped = bw == d.gains.observer_bandwidth
        if shipped and flown is not None:
            s = flown
        else:
            s = summary(run('dtdo_q', runs, seed, {'a1': g.a1[0], 'zeta': g.zeta[0],
                                                   'observer_bandwidth': bw},
                            duration, workers=workers, sensors=True))
        worst, where, _ = box_radius(model, g, d.box)
        out.append({'observer_bandwidth': bw, 'a1': g.a1[0], 'zeta': g.zeta[0],
                    'shipped': shipped,
                    'success_rate': s['success_rate'],
                    'success_interval_95': s['success_interval_95'],
                    'by_stream': {k: v['success_rate'] for k, v in s['by_stream'].items()},
                    'misses': s['misses'], 'worst_radius': worst, 'worst_case': where,
                    'robust': worst <= LIMIT})
    return out


def _pct(v):
    return 'n/a' if v is None else f'{100 * v:.1f}%'


def render(results, command='dtdo bench montecarlo'):
    """Return docs/montecarlo.md from :func:`regenerate`'s results."""
    streams = ', '.join(f'{k} ({v["rate"]:g} Hz, {1e3 * v["jitter"]:g} ms jitter, '
                        f'{100 * v["drop"]:g}% lost)' for k, v in STREAMS.items())
    lines = ['# Monte Carlo: fault, delay, inertia and sensor draws', '',
             f'Generated by `{command}` from `benchmarks/montecarlo.json`; do not edit by hand.',
             '',
             f'{results["runs"]} draws (seed {results["seed"]}, {results["duration"]:g} s each) '
             "on the paper's model: fault type, onset, axis and size, delay up to 0.3 T0, "
             'inertia +-20%. Success: bounded and post-fault RMS (worst axis) below '
             f'{SUCCESS_RMS:g} rad, over the draws some controller can survive (a stuck '
             'actuator or a total loss leaves its axis no authority: counted apart). Each '
             "controller flies the paper model's tuned gains (BENCHMARKS.md): on the tick "
             'those tuned on the tick (`paper`), through the streams those tuned through '
             "PX4's odometry (`paper_stream`), and again with the tick's (`pid_tick` ...); "
             "`dtdo_default` flies the node's, untuned.", '']
    for sensors, title, text in (
            (False, 'On the tick', 'Every tick measures the state at the tick, with white '
             'noise up to 1 mrad / 10 mrad/s.'),
            (True, 'Through real Imu streams', f'Each draw is measured through one of {streams}'
             f', one stream realization per {SENSOR_BATCH} draws, with the BMI088\'s gyro '
             'noise at its rate times a factor in [0.5, 2].')):
        rows = [r for r in results['rows'] if bool(r.get('sensors')) == sensors]
        lines += [f'## {title}', '', text, '',
                  '| controller | success | Wilson 95% | diverged | RMS p50 | p90 | p99 |' +
                  (' ' + ' | '.join(STREAMS) + ' |' if sensors else ''),
                  '|---|---|---|---|---|---|---|' + ('---|' * len(STREAMS) if sensors else '')]
        for r in rows:
            lo, hi = r['success_interval_95']
            p = r['rms_post_worst_axis']
            rms = ['n/a' if p[k] is None else f'{p[k]:.2e}' for k in ('p50', 'p90', 'p99')]
            cells = [r['controller'], _pct(r['success_rate']), f'[{_pct(lo)}, {_pct(hi)}]',
                     str(r['diverged']), *rms]
            if sensors:
                cells += [f'{_pct(s["success_rate"])} of {s["survivable_runs"]}'
                          for s in r['by_stream'].values()]
            lines.append('| ' + ' | '.join(cells) + ' |')
        lines += ['', *_misses_table(rows), '']
    return '\n'.join(lines + _sweep_lines(results.get('bandwidth_sweep')))


README_CONTROLLERS = ('dtdo_default', 'dtdo_q', 'pid', 'indi', 'ladrc')


def readme_table(results):
    """
    Return the README's lines: success of the shipped DTDO and the tuned controllers.

    On the tick and through the streams (each with its Wilson 95% interval), then the
    shipped design with the faster Q-filters of the sweep, through the streams only.
    """
    def cell(r):
        lo, hi = r['success_interval_95']
        return f'{_pct(r["success_rate"])} [{_pct(lo)}, {_pct(hi)}]'

    rows = {(r['controller'], r['sensors']): r for r in results['rows']}
    lines = ['| Monte Carlo, survivable draws | on the tick | through the streams | ' +
             ' | '.join(STREAMS) + ' |', '|---|---|---|' + '---|' * len(STREAMS)]
    for name in README_CONTROLLERS:
        tick, streamed = rows[(name, False)], rows[(name, True)]
        label = f'{name} (shipped)' if name == 'dtdo_default' else f'{name} (tuned)'
        lines.append(f'| {label} | {cell(tick)} | {cell(streamed)} | ' + ' | '.join(
            _pct(streamed['by_stream'][k]['success_rate']) for k in STREAMS) + ' |')
    for r in results.get('bandwidth_sweep') or ():
        if r['shipped']:
            continue
        state = 'robust' if r['robust'] else f'worst radius {r["worst_radius"]:.2f} in its box'
        lines.append(f'| dtdo_default, {r["observer_bandwidth"]:g} Hz Q-filter ({state}) | | '
                     f'{cell(r)} | ' + ' | '.join(_pct(r['by_stream'][k]) for k in STREAMS)
                     + ' |')
    return lines


def _misses_table(rows):
    """Return the lines of a table: each controller's misses by draw kind and axis."""
    keys = [f'{k} {a}' for k in _KINDS.values() for a in _AXES]
    lines = ['Misses (survivable draws not within the bound) by what the draw does and on which '
             'axis: an additive fault, a loss of effectiveness, or no fault but a torque step.',
             '', '| controller | ' + ' | '.join(keys) + ' |', '|---|' + '---|' * len(keys)]
    for r in rows:
        lines.append('| ' + ' | '.join([r['controller'], *(str(r['misses'][k]) for k in keys)])
                     + ' |')
    return lines


def _sweep_lines(sweep):
    """Return the section on the shipped design's Q-filter bandwidth (none without rows)."""
    if not sweep:
        return []
    from ..analysis.design import LIMIT

    a1 = sweep[0]['a1']
    lines = ['## The shipped design\'s Q-filter against the stream draws', '',
             f'The node\'s design (a1 = zeta = {a1:g}) with faster Q-filters over the same '
             'draws through the streams, beside the largest spectral radius over the '
             f'design\'s box (`dtdo design`; a design stays at or below {LIMIT:g}). A faster '
             'filter rejects a torque step sooner, and leaves the box.', '',
             '| observer.bandwidth (Hz) | success | Wilson 95% | ' + ' | '.join(STREAMS) +
             ' | misses: steps / additive / loss | worst radius over the box | |',
             '|---|---|---|' + '---|' * len(STREAMS) + '---|---|---|']
    for r in sweep:
        lo, hi = r['success_interval_95']
        m = r['misses']
        kinds = ' / '.join(str(sum(m[f'{k} {a}'] for a in _AXES))
                           for k in ('step', 'additive', 'loss'))
        cells = [f'{r["observer_bandwidth"]:g}', _pct(r['success_rate']),
                 f'[{_pct(lo)}, {_pct(hi)}]', *(_pct(r['by_stream'][k]) for k in STREAMS),
                 kinds, f'{r["worst_radius"]:.3f} ({r["worst_case"]})',
                 'shipped' if r['shipped'] else 'robust' if r['robust'] else
                 'unstable there' if r['worst_radius'] >= 1.0 else 'past the limit']
        lines.append('| ' + ' | '.join(cells) + ' |')
    return lines + ['']
