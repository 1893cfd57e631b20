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
from .benchmark import COMMAND_LIMIT, CONTROLLERS, EXTRA, Case, evaluate, feasible
from ..core import defaults as D

SUCCESS_RMS = 1e-2  # rad: a run succeeds if it stays bounded with post-fault RMS below this
_NODE = {'a1': D.NODE_A1[0], 'zeta': D.NODE_ZETA[0]}
DEFAULT_GAINS = {'dtdo': _NODE, 'dtdo_q': {**_NODE, 'observer_bandwidth': 10.0},
                 'dtdo_none': _NODE, 'pid': {}, 'indi': {}, 'ladrc': {},
                 **{k: g for k, (_, g) in EXTRA.items()}}
NAMES = (*CONTROLLERS, *EXTRA)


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


def wilson(successes, trials, z=1.959963984540054):
    """Return the Wilson score interval (low, high) of a success rate (95% by default)."""
    if trials == 0:
        return (0.0, 1.0)
    p = successes / trials
    den = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / den
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def _batch(args):
    """Worker: simulate one batch; return (index, worst-axis RMS, diverged)."""
    index, name, gains, cond, duration, seed, airframe = args
    per_run = {k: np.full(cond.n, v) if np.ndim(v) == 0 else v for k, v in gains.items()}
    res = evaluate(name, per_run, Case('draws', '', cond, airframe, duration=duration),
                   seed=seed)
    return index, res.rms_post.max(axis=1), res.diverged


def run(name, runs=1000, seed=0, gains=None, duration=20.0, batch_size=500, scheduler=None,
        workers=2, airframe=None):
    """
    Return per-run figures of controller ``name`` over ``runs`` draws.

    ``scheduler``: None for a local process pool of ``workers`` processes, a Dask
    scheduler address, or a ``distributed.Client``. ``airframe``: a shipped
    airframe name (config/airframes) to fly instead of the paper's model.
    """
    if name not in NAMES:
        from ..core.exceptions import ParameterError
        raise ParameterError(f'controller: expected one of {", ".join(NAMES)}, got {name!r}')
    limit = COMMAND_LIMIT
    if airframe is not None:
        from .benchmark import _scenario
        limit = _scenario(airframe).gains.command_limit  # validates the name, one message
    cond = draw(runs, seed, limit)
    gains = DEFAULT_GAINS[name] if gains is None else gains
    jobs = [(i, name, gains, cond.take(slice(s, s + batch_size)), duration, seed, airframe)
            for i, s in enumerate(range(0, cond.n, batch_size))]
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
    out.sort(key=lambda r: r[0])
    rms = np.concatenate([r[1] for r in out])
    diverged = np.concatenate([r[2] for r in out])
    steps = int(cond.n * round(duration / 0.01) * 10)
    return {'controller': name, 'rms_post': rms, 'diverged': diverged, 'conditions': cond,
            'wall_s': wall, 'integration_steps': steps, 'airframe': airframe}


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
    can = survivable(result['conditions'])
    alive, dead = can & event, ~can & event
    finite = rms[alive & np.isfinite(rms)]
    pct = {f'p{q}': float(np.percentile(finite, q)) if len(finite) else None
           for q in (50, 90, 99)}
    wins, trials = int(ok[alive].sum()), int(alive.sum())
    low, high = wilson(wins, trials)
    return {'controller': result['controller'], 'airframe': result.get('airframe'),
            'runs': int(len(rms)), 'survivable_runs': trials,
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
