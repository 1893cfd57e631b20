r"""
Vectorized closed-loop simulation of many runs at once (benchmarks, Monte Carlo, tuning).

All n runs share the reference (the paper's erf profile by default), the
control period and the controller type; each run has its own conditions
(:class:`Conditions`): fault type, onset, magnitude and time constant, torque
step, disturbance amplitude, sensor noise, input delay, inertia mismatch.
The plant is the continuous model integrated with RK4 at ``integration_step``
(1 ms) under a held input; an input delay is rounded to whole integration
steps. Figures are accumulated on line (no (n, k, 3) history unless asked),
so 10 000 runs fit in memory.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from .model import QuadModel
from .references import ErfReference

NONE, ADDITIVE, LOSS, STUCK = 0, 1, 2, 3
FAULT_CODES = {'none': NONE, 'additive': ADDITIVE, 'loss_of_effectiveness': LOSS,
               'stuck': STUCK}
RECOVERY_BAND = 1e-3  # rad: "back within 1 mrad"
DIVERGED = 1e3


@dataclass
class Conditions:
    """
    Per-run conditions, arrays of length n (vectors (n, 3)).

    Attributes
    ----------
    fault_type : int array
        :data:`NONE`, :data:`ADDITIVE`, :data:`LOSS` or :data:`STUCK`.
    fault_onset : array (s)
    fault_magnitude : (n, 3) array
        additive mu (control units), lost fraction, or the stuck value.
    fault_axes : (n, 3) bool array
    fault_time_constant : array (s), 0 = step.
    step_torque : (n, 3) array
        Constant disturbance in control units from ``fault_onset``.
    disturbance_amplitude : array
        Amplitude of each of the paper's two sines (paper 0.002).
    noise_angle, noise_rate : arrays (rad, rad/s) std.
    delay : array, input delay in units of T0.
    inertia_scale : array, true / model inertia.

    """

    fault_type: np.ndarray
    fault_onset: np.ndarray
    fault_magnitude: np.ndarray
    fault_axes: np.ndarray
    fault_time_constant: np.ndarray
    step_torque: np.ndarray
    disturbance_amplitude: np.ndarray
    noise_angle: np.ndarray
    noise_rate: np.ndarray
    delay: np.ndarray
    inertia_scale: np.ndarray
    run_id: np.ndarray = None

    def __post_init__(self):
        if self.run_id is None:
            self.run_id = np.zeros(len(self.fault_type), dtype=np.int64)

    @property
    def n(self):
        """Return the number of runs."""
        return len(self.fault_type)

    @classmethod
    def nominal(cls, n, **changes):
        """Return paper disturbances, no fault, noise or delay, exact model; then ``changes``."""
        base = dict(fault_type=np.zeros(n, dtype=int), fault_onset=np.full(n, 10.0),
                    fault_magnitude=np.zeros((n, 3)), fault_axes=np.ones((n, 3), dtype=bool),
                    fault_time_constant=np.ones(n), step_torque=np.zeros((n, 3)),
                    disturbance_amplitude=np.full(n, 0.002), noise_angle=np.zeros(n),
                    noise_rate=np.zeros(n), delay=np.zeros(n), inertia_scale=np.ones(n),
                    run_id=np.zeros(n, dtype=np.int64))
        for k, v in changes.items():
            base[k] = np.broadcast_to(np.asarray(v), np.shape(base[k])).copy()
        return cls(**base)

    def take(self, idx):
        """Return the conditions of runs ``idx``."""
        return Conditions(**{k: getattr(self, k)[idx] for k in self.__dataclass_fields__})

    @staticmethod
    def concat(parts):
        """Concatenate several Conditions."""
        return Conditions(**{k: np.concatenate([getattr(p, k) for p in parts])
                             for k in Conditions.__dataclass_fields__})


@dataclass
class BatchResult:
    """
    Figures per run (arrays of length n; vectors (n, 3)), rad unless noted.

    ``recovery_time`` is the time after the onset until the error stays within
    1 mrad (inf if it never does, nan without a fault window).
    """

    rms_pre: np.ndarray
    rms_post: np.ndarray
    peak_post: np.ndarray
    recovery_time: np.ndarray
    peak_command: np.ndarray
    diverged: np.ndarray
    steps: int
    history: dict = field(default_factory=dict)


_M1, _M2, _G = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB), \
    np.uint64(0x9E3779B97F4A7C15)


def gaussian(keys, step, m):
    """
    Return (n, m) standard normals that depend only on (key, step, column).

    Counter-based: splitmix64 of the counter, then Box-Muller, so a run's noise
    is reproducible whatever batch, process or cluster simulates it.
    """
    half = (m + 1) // 2
    ctr = (keys.astype(np.uint64)[:, None] * _G
           + np.uint64(step * 2 * half) + np.arange(2 * half, dtype=np.uint64)[None, :])
    z = ctr ^ (ctr >> np.uint64(30))
    z = z * _M1
    z = z ^ (z >> np.uint64(27))
    z = z * _M2
    z = z ^ (z >> np.uint64(31))
    u = ((z >> np.uint64(11)).astype(np.float64) + 0.5) * (1.0 / 9007199254740992.0)
    u1, u2 = u[:, :half], u[:, half:]
    r = np.sqrt(-2.0 * np.log(u1))
    return np.concatenate([r * np.cos(2 * np.pi * u2), r * np.sin(2 * np.pi * u2)], 1)[:, :m]


def _reference_table(reference, k_total, t0):
    t = np.arange(k_total + 3) * t0
    s = [reference.sample(x) for x in t]
    return np.array([a for a, _ in s]), np.array([r for _, r in s])


def simulate_batch(controller, model: QuadModel, cond: Conditions, duration=30.0,
                   reference=None, command_limit=30.0, integration_step=1e-3, seed=0,
                   history=False):
    """
    Run ``controller`` (a :class:`~dtdo_attitude.baselines.BatchController`) on n runs.

    Parameters
    ----------
    controller : BatchController
        Shared by all runs (its gains may be per-run arrays).
    model : QuadModel
        The controller's model; the plant's inertia is scaled per run.
    cond : Conditions
        Per-run conditions.
    duration : float
        Simulated time (s).
    reference : Reference, optional
        Shared by all runs; the paper's erf profile by default.
    integration_step : float
        RK4 step (s); the control period must be a multiple of it.
    command_limit : float or (3,)
        Per-axis |U| saturation (control units), the same for every controller.
    seed : int
        Seed of the sensor noise (combined with each run's ``run_id``).
    history : bool
        Keep the (k, n, 3) attitude error and command series (small n only).

    """
    with np.errstate(over='ignore', invalid='ignore'):  # diverging runs are caught below
        return _simulate(controller, model, cond, duration, reference, command_limit,
                         integration_step, seed, history)


def _simulate(controller, model, cond, duration, reference, command_limit, integration_step,
              seed, history):
    n, t0 = cond.n, model.sample_period
    k_total = int(round(duration / t0))
    n_sub = max(1, int(round(t0 / integration_step)))
    h = t0 / n_sub
    ref_a, ref_r = _reference_table(reference or ErfReference(), k_total, t0)
    keys = cond.run_id.astype(np.int64) + np.int64(1_000_003) * np.int64(seed)
    alpha = np.asarray(model.alpha)[None, :] * 1.0
    beta_true = np.asarray(model.beta)[None, :] / cond.inertia_scale[:, None]
    # alpha is a ratio of inertias: unchanged by a common scale.
    lim = np.broadcast_to(np.asarray(command_limit, dtype=float), (3,))
    delay_sub = np.rint(cond.delay * n_sub).astype(int)[:, None]
    x1, x2 = np.zeros((n, 3)), np.zeros((n, 3))
    u_prev = np.zeros((n, 3))
    controller.reset(n)
    onset = cond.fault_onset[:, None]
    tau = cond.fault_time_constant[:, None]
    mag = cond.fault_magnitude * cond.fault_axes
    kind = cond.fault_type[:, None]
    amp = cond.disturbance_amplitude[:, None]
    sq_pre, sq_post = np.zeros((n, 3)), np.zeros((n, 3))
    n_pre, n_post = np.zeros((n, 1)), np.zeros((n, 1))
    peak_post, peak_u = np.zeros((n, 3)), np.zeros((n, 3))
    last_out = np.full(n, -np.inf)
    dead = np.zeros(n, dtype=bool)
    hist_e, hist_u = ([], []) if history else (None, None)
    w1, w2 = math.pi, 10.0 * math.pi

    def inputs(u, t):
        """Return the produced input and the external acceleration at t, (n, 3) each."""
        active = t >= onset - 1e-12
        s = np.maximum(t - onset, 0.0)
        shape = np.where(tau > 0, -np.expm1(-s / np.where(tau > 0, tau, 1.0)), 1.0)
        eff = np.where(active & (kind == ADDITIVE), u + mag * shape, u)
        eff = np.where(active & (kind == LOSS) & cond.fault_axes, eff * (1.0 - mag), eff)
        eff = np.where(active & (kind == STUCK) & cond.fault_axes, cond.fault_magnitude, eff)
        d = amp * (math.sin(w1 * t) + math.sin(w2 * t))
        return eff + np.where(active, cond.step_torque, 0.0), d

    def deriv(p1, p2, u, t):
        eff, d = inputs(u, t)
        f = alpha * np.stack([p2[:, 1] * p2[:, 2], p2[:, 0] * p2[:, 2], p2[:, 0] * p2[:, 1]], 1)
        return p2 + d, f + beta_true * eff + d

    noisy = bool(np.any(cond.noise_angle > 0) or np.any(cond.noise_rate > 0))
    for k in range(k_total):
        t = k * t0
        e = x1 - ref_a[k]
        post = t >= cond.fault_onset
        ae = np.abs(e)
        sq_pre += np.where(post[:, None], 0.0, e * e)
        sq_post += np.where(post[:, None], e * e, 0.0)
        n_pre += ~post[:, None]
        n_post += post[:, None]
        peak_post = np.where(post[:, None], np.maximum(peak_post, ae), peak_post)
        last_out = np.where(post & (ae.max(axis=1) > RECOVERY_BAND), t, last_out)
        if noisy:
            g = gaussian(keys, k, 6)
            m1 = x1 + cond.noise_angle[:, None] * g[:, :3]
            m2 = x2 + cond.noise_rate[:, None] * g[:, 3:]
        else:
            m1, m2 = x1, x2
        u = controller.update(m1, m2, ref_a[k:k + 3][:, None, :], ref_r[k:k + 3][:, None, :])
        u = np.clip(np.nan_to_num(u, nan=0.0, posinf=lim.max(), neginf=-lim.max()), -lim, lim)
        controller.applied(u)
        peak_u = np.maximum(peak_u, np.abs(u))
        if history:
            hist_e.append(e.copy())
            hist_u.append(u.copy())
        for s in range(n_sub):
            ts = t + s * h
            us = np.where(s < delay_sub, u_prev, u)
            k1a, k1b = deriv(x1, x2, us, ts)
            k2a, k2b = deriv(x1 + 0.5 * h * k1a, x2 + 0.5 * h * k1b, us, ts + 0.5 * h)
            k3a, k3b = deriv(x1 + 0.5 * h * k2a, x2 + 0.5 * h * k2b, us, ts + 0.5 * h)
            k4a, k4b = deriv(x1 + h * k3a, x2 + h * k3b, us, ts + h)
            x1 = x1 + h / 6.0 * (k1a + 2 * k2a + 2 * k3a + k4a)
            x2 = x2 + h / 6.0 * (k1b + 2 * k2b + 2 * k3b + k4b)
        u_prev = u
        bad = ~(np.isfinite(x1).all(1) & np.isfinite(x2).all(1)) | \
            (np.abs(x1).max(1) > DIVERGED) | (np.abs(x2).max(1) > DIVERGED)
        if bad.any():
            dead |= bad
            x1[bad], x2[bad] = 0.0, 0.0  # frozen: keeps the arithmetic finite for the rest
    end = k_total * t0
    with np.errstate(invalid='ignore', divide='ignore'):
        rms_pre = np.sqrt(sq_pre / n_pre)
        rms_post = np.sqrt(sq_post / n_post)
    rec = np.where(last_out < cond.fault_onset, 0.0, last_out + t0 - cond.fault_onset)
    rec = np.where(last_out >= end - t0, np.inf, rec)
    rec = np.where(n_post[:, 0] == 0, np.nan, rec)
    for arr in (rms_pre, rms_post, peak_post):
        arr[dead] = np.inf
    rec[dead] = np.inf
    out = BatchResult(rms_pre, rms_post, peak_post, rec, peak_u, dead, k_total * n_sub * n)
    if history:
        out.history = {'t': np.arange(k_total) * t0, 'error': np.array(hist_e),
                       'command': np.array(hist_u)}
    return out
