"""
Kernels kept twice, and what the twin buys: one run in plain floats beside the array kernel.

The law is written once (:class:`~dtdo_attitude.core.controller.DtdoController`
runs one vehicle or a batch of candidates). Three kernels of the rigid body keep
a one-run twin in plain floats, because a real-time plant calls them 1000 times
a second on 3- and 4-vectors, where numpy's per-call cost is most of the work:

- the Euler extraction: :func:`~dtdo_attitude.core.euler.euler_nearest` and
  :func:`~dtdo_attitude.sim.rigid_body.euler_nearest_array`;
- the mixer: :meth:`~dtdo_attitude.core.mixer.Mixer.allocate_one` and
  :meth:`~dtdo_attitude.core.mixer.Mixer.allocate` (the plant's and the controller's);
- the rigid-body hold (one physics step): ``_hold_one`` and ``_hold_general``.

Each pair is tested equal (``test/test_rigid_body.py``). :func:`measure` times
both on one run, and the array kernel per run on a tuning batch, so that a twin
whose saving is gone can be deleted on the figures.
"""

import math
import time

import numpy as np

from ..core.euler import euler_nearest, quaternion_from_euler


def _per_call(fn, repeats):
    """Return the median over 5 rounds of the time per call of ``fn()`` (µs)."""
    rounds = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeats):
            fn()
        rounds.append((time.perf_counter() - t0) / repeats * 1e6)
    return float(np.median(rounds))


def _scenario():
    from ..params.scenario import load

    return load('airframe', None, airframe='crazyflie')


def _plant(runs=1):
    """Return a crazyflie rigid body of ``runs`` runs at its initial state."""
    from ..sim import build
    from ..sim.rigid_body import RigidBodyPlant

    s = _scenario()
    if runs == 1:
        return build.plant(s)
    plant = RigidBodyPlant(s.model, s.airframe, n=runs)
    plant.reset()
    return plant


def measure(repeats=2000, runs=96):
    """
    Time each twin pair; return ``{kernel: {one_run_us, array_one_run_us, ratio, ...}}``.

    ``one_run_us``: the float twin per call; ``array_one_run_us``: the array kernel
    on one run; ``ratio``: the second over the first (what the twin saves per
    call); ``array_per_run_us``: the array kernel per run on ``runs`` runs at once
    (the tuning batch's cost, which the float twin could not serve).
    """
    from ..sim.rigid_body import euler_nearest_array

    rng = np.random.default_rng(0)
    q = np.array(quaternion_from_euler(0.3, -0.2, 1.1))
    pred = (0.31, -0.19, 1.12)
    q1, p1 = q[None], np.array([pred])
    qn = np.repeat(q1, runs, axis=0) + 1e-3 * rng.standard_normal((runs, 4))
    qn /= np.linalg.norm(qn, axis=1, keepdims=True)
    pn = np.repeat(p1, runs, axis=0)
    qt = tuple(q.tolist())
    out = {'euler': (_per_call(lambda: euler_nearest(qt, pred), repeats),
                     _per_call(lambda: euler_nearest_array(q1, p1), repeats),
                     _per_call(lambda: euler_nearest_array(qn, pn), repeats // 10) / runs)}

    one = _plant(1)
    many = _plant(runs)
    moment = (2e-4, -1e-4, 5e-5)
    m1, a1 = np.array([moment]), np.zeros((1, 3))
    mn, an = np.repeat(m1, runs, axis=0), np.zeros((runs, 3))
    out['mixer'] = (_per_call(lambda: one._allocate_one(moment, 0.0, 0.0), repeats),
                    _per_call(lambda: one.allocate(m1, a1), repeats),
                    _per_call(lambda: many.allocate(mn, an), repeats // 10) / runs)

    fast, general = _plant(1), _plant(1)
    general._hold = general._hold_general
    k = [0]

    def command():  # a new command every 10 physics steps, as from a 100 Hz controller
        k[0] += 1
        return np.array([[1e-3 * math.sin(0.05 * (k[0] // 10)), 0.0, 0.0]])

    def step(plant):
        return lambda: plant.advance(command(), 1e-3)

    un = np.zeros((runs, 3))
    out['hold'] = (_per_call(step(fast), repeats), _per_call(step(general), repeats),
                   _per_call(lambda: many.advance(un, 1e-3), repeats // 10) / runs)
    return {name: {'one_run_us': round(a, 2), 'array_one_run_us': round(b, 2),
                   'ratio': round(b / a, 1), 'array_per_run_us': round(c, 2), 'runs': runs}
            for name, (a, b, c) in out.items()}


def render(twins, command='dtdo bench twins'):
    """Return the BENCHMARKS.md section for :func:`measure`'s figures (lines)."""
    lines = ['## Kernels kept twice', '',
             'The law is one kernel for one vehicle and for a batch of candidates. Three '
             'rigid-body kernels keep a one-run twin in plain floats, because a real-time '
             'plant calls them 1000 times a second on 3- and 4-vectors, where numpy\'s '
             'per-call cost is most of the work; each pair is tested equal '
             '(`test/test_rigid_body.py`). Median of 5 rounds, this machine, '
             f'`{command}`:', '',
             '| kernel | float twin, one run (µs) | array kernel, one run (µs) | '
             'saved (x) | array kernel per run, batch of '
             f'{next(iter(twins.values()))["runs"]} (µs) |', '|---|---|---|---|---|']
    names = {'euler': 'Euler extraction', 'mixer': 'mixer (PX4 air-mode-off order)',
             'hold': 'rigid-body hold, one 1 ms RK4 step (a new command every 10)'}
    for key in sorted(twins, key=lambda k: (list(names).index(k) if k in names else 9, k)):
        row = twins[key]
        lines.append(f'| {names.get(key, key)} | {row["one_run_us"]:.2f} | '
                     f'{row["array_one_run_us"]:.2f} | {row["ratio"]:.1f} | '
                     f'{row["array_per_run_us"]:.2f} |')
    return lines + ['']


__all__ = ['measure', 'render']
