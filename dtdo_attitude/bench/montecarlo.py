"""
Monte Carlo over fault, noise, delay and inertia draws; local process pool or Dask.

Runs are drawn from one seed up front (:func:`draw`), cut into batches, and
each batch is simulated vectorized (:func:`~dtdo_attitude.batch.simulate_batch`)
with counter-based sensor noise keyed by each run's index. The result
therefore depends only on the seed, not on the batch size or where the batches ran: a local
``ProcessPoolExecutor`` (default) or a Dask distributed cluster
(``scheduler='tcp://host:8786'`` or a ``distributed.Client``).
"""

import math
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ..bench.baselines import CONTROLLERS
from ..sim.batch import ADDITIVE, LOSS, NONE, STUCK, Conditions
from .benchmark import COMMAND_LIMIT, EXTRA, feasible, controller_kind, evaluate
from ..core import defaults as D
from ..core.model import QuadModel

SUCCESS_RMS = 1e-2  # rad: a run succeeds if it stays bounded with post-fault RMS below this
_NODE = {'a1': D.NODE_A1[0], 'zeta': D.NODE_ZETA[0]}
DEFAULT_GAINS = {'dtdo': _NODE, 'dtdo_none': _NODE,
                 'pid': {}, 'indi': {}, 'ladrc': {}, **{k: g for k, (_, g) in EXTRA.items()}}
NAMES = (*CONTROLLERS, *EXTRA)


def draw(runs, seed=0):
    """Return :class:`Conditions` for ``runs`` random scenarios (seeded)."""
    rng = np.random.default_rng(seed)
    n = int(runs)
    kinds = rng.choice([ADDITIVE, LOSS, STUCK, NONE], size=n, p=[0.4, 0.3, 0.1, 0.2])
    axis = rng.integers(0, 3, n)
    axes = np.zeros((n, 3), dtype=bool)
    axes[np.arange(n), axis] = True
    mag = np.zeros((n, 3))
    size = np.select([kinds == ADDITIVE, kinds == LOSS, kinds == STUCK],
                     [rng.uniform(2.0, 10.0, n) * rng.choice([-1, 1], n),
                      rng.uniform(0.2, 0.8, n), rng.uniform(-5.0, 5.0, n)], 0.0)
    mag[np.arange(n), axis] = size
    step = np.zeros((n, 3))
    step[np.arange(n), axis] = np.where(kinds == NONE, rng.uniform(-0.3, 0.3, n)
                                        * COMMAND_LIMIT, 0.0)  # 'none' draws a torque step
    noise = rng.uniform(0.0, 1e-3, n)
    return Conditions.nominal(
        n, fault_type=kinds, fault_onset=rng.uniform(5.0, 15.0, n), fault_magnitude=mag,
        fault_axes=axes, fault_time_constant=rng.uniform(0.0, 1.0, n), step_torque=step,
        noise_angle=noise, noise_rate=10.0 * noise, delay=rng.uniform(0.0, 0.3, n),
        inertia_scale=rng.uniform(0.8, 1.2, n), run_id=np.arange(n))


def _batch(args):
    """Worker: simulate one batch; return (index, worst-axis RMS, diverged)."""
    index, name, gains, cond, duration, seed = args
    per_run = {k: np.full(cond.n, v) if np.ndim(v) == 0 else v for k, v in gains.items()}
    res = evaluate(controller_kind(name), per_run, cond, QuadModel(), duration, seed=seed)
    return index, res.rms_post.max(axis=1), res.diverged


def run(name, runs=1000, seed=0, gains=None, duration=20.0, batch_size=500, scheduler=None,
        workers=2):
    """
    Return per-run figures of controller ``name`` over ``runs`` draws.

    ``scheduler``: None for a local process pool of ``workers`` processes, a Dask
    scheduler address, or a ``distributed.Client``.
    """
    if name not in NAMES:
        from ..core.exceptions import ParameterError
        raise ParameterError(f'controller: expected one of {", ".join(NAMES)}, got {name!r}')
    cond = draw(runs, seed)
    gains = DEFAULT_GAINS[name] if gains is None else gains
    jobs = [(i, name, gains, cond.take(slice(s, s + batch_size)), duration, seed)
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
            'wall_s': wall, 'integration_steps': steps}


def summary(result):
    """Return success rate and error percentiles of a :func:`run` result."""
    rms, div = result['rms_post'], result['diverged']
    ok = (~div) & (rms < SUCCESS_RMS)
    finite = rms[np.isfinite(rms)]
    pct = {f'p{q}': float(np.percentile(finite, q)) if len(finite) else None
           for q in (50, 90, 99)}
    return {'controller': result['controller'], 'runs': int(len(rms)),
            'success_rate': float(ok.mean()), 'diverged': int(div.sum()),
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
    ok = feasible(name, cand, QuadModel())
    idx = np.flatnonzero(ok)
    if not len(idx):
        return None, math.inf
    base = draw(runs, seed)
    cond = Conditions.concat([base] * len(idx))
    gains = {k: np.repeat(v[idx], runs) for k, v in cand.items()}
    res = evaluate(name, gains, cond, QuadModel(), duration, seed=seed)
    worst = np.where(res.diverged, np.inf, res.rms_post.max(axis=1)).reshape(len(idx), runs)
    score = np.median(worst, axis=1)
    best = int(np.argmin(score))
    return {k: float(v[idx[best]]) for k, v in cand.items()}, float(score[best])
