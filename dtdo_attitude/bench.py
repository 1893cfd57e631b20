"""
Speed figures of the core: one controller step, and the offline simulator.

These are measurements, printed with percentiles; no test asserts them.
"""

import time

import numpy as np

from . import scenario as sc
from .controller import DtdoController, DtdoGains
from .model import QuadModel
from .simulate import simulate
from .types import AttitudeState, ReferencePreview


def controller_step_times(repeats=20000, discretization='zoh'):
    """Return per-call times (s) of :meth:`DtdoController.update` on varying states."""
    ctrl = DtdoController(QuadModel(), DtdoGains(discretization=discretization))
    rng = np.random.default_rng(1)
    states = [AttitudeState(tuple(rng.normal(0, 0.1, 3).tolist()),
                            tuple(rng.normal(0, 0.1, 3).tolist())) for _ in range(256)]
    ref = ReferencePreview(((0.1, 0.2, 0.0), (0.1, 0.2, 0.0), (0.1, 0.2, 0.0)))
    clock = time.perf_counter_ns
    out = np.empty(repeats)
    for i in range(repeats):
        s = states[i & 255]
        t = clock()
        ctrl.update(s, ref)
        out[i] = clock() - t
    return out * 1e-9


def run_core_bench(repeats=20000, sim_repeats=5):
    """Return the figures the README quotes (µs and real-time factors)."""
    step = controller_step_times(repeats)
    scen = sc.load('paper', {'plant': 'continuous', 'discretization': 'zoh'})
    walls = []
    for _ in range(sim_repeats):
        t = time.perf_counter()
        simulate(scen)
        walls.append(time.perf_counter() - t)
    walls = np.array(walls)
    return {
        'controller_step_us': {'p50': float(np.percentile(step, 50) * 1e6),
                               'p99': float(np.percentile(step, 99) * 1e6),
                               'samples': int(repeats)},
        'paper_30s_continuous_zoh': {'wall_s_median': float(np.median(walls)),
                                     'realtime_factor_median': float(scen.duration
                                                                     / np.median(walls)),
                                     'realtime_factor_min': float(scen.duration / walls.max()),
                                     'runs': int(sim_repeats)},
    }
