r"""
Plants that stand in for the vehicle, vectorised over n runs.

Every simulation uses these classes: ``dtdo sim`` (n = 1), the batch engine
and Monte Carlo (n runs), and ``quad_plant_sim``'s real-time loop (n = 1,
variable steps). Each follows :class:`Plant`: :meth:`~Plant.advance` holds a
command for a duration (zero-order hold), optionally holding the
``previous`` command for the first ``switch`` seconds (an exact sub-sample
input delay), and updates ``attitude`` and ``rates`` (n, 3). After each call
``last_disturbance`` (n, 3) holds the true lumped disturbance at the start of
that interval in control units, :math:`(U_{eff} - U) + d_2/\beta`, which is
what the observer's :math:`\hat D_2/(T_0\beta)` estimates.

The one integration kernel is :func:`rk4_steps`; its arithmetic is written
per component, so the same lines run on floats (one vehicle, fast scalar
Python) and on arrays of runs.

References
----------
Paper, the continuous model and the Euler discrete model (with
:math:`D_1 = T_0 d_1`, :math:`D_2 = T_0\beta\mu + T_0 d_2`).

"""

import math
from typing import Protocol

import numpy as np

from ..core import defaults as D
from ..core.exceptions import ParameterError, StateError
from ..core.model import QuadModel, coupling_terms
from ..core.types import AttitudeState
from ..core.validation import positive
from .disturbances import NoDisturbance
from .faults import NoFault

_TOL = 1e-12
_ZERO3 = np.zeros(3)


class Plant(Protocol):
    """A simulated vehicle (attitude only), n runs at once."""

    model: QuadModel
    n: int
    time: float
    attitude: np.ndarray
    rates: np.ndarray
    last_disturbance: np.ndarray

    def reset(self, attitude=None, rates=None, time: float = 0.0) -> None:
        """Set the state (n, 3) and the clock (s)."""

    def advance(self, command, duration=None, previous=None, switch=0.0) -> None:
        """Hold ``command`` (n, 3; control units) for ``duration`` seconds."""


def rk4_steps(x, alpha, hs, w, g):
    r"""
    RK4 steps of :math:`\dot X_1 = X_2 + d_1,\ \dot X_2 = F(X_2) + g`, one per entry of ``hs``.

    ``x`` is ``(phi, theta, psi, p, q, r)``; for step i, ``w[3i:3i + 3]`` and
    ``g[3i:3i + 3]`` hold :math:`d_1` and :math:`g = \beta U_{eff} + d_2` at
    its stage times t, t + h/2 and t + h, three components each. Components
    and steps are floats or arrays of runs alike: the one kernel serves one
    vehicle (plain floats) and a batch of runs (arrays).
    """
    phi, theta, psi, p, q, r = x
    for i, h in enumerate(hs):
        j = 3 * i
        w0, w1, w2, g0, g1, g2 = w[j], w[j + 1], w[j + 2], g[j], g[j + 1], g[j + 2]
        hh = 0.5 * h
        f = coupling_terms(alpha, p, q, r)
        ap1, aq1, ar1 = f[0] + g0[0], f[1] + g0[1], f[2] + g0[2]
        p2, q2, r2 = p + hh * ap1, q + hh * aq1, r + hh * ar1
        f = coupling_terms(alpha, p2, q2, r2)
        ap2, aq2, ar2 = f[0] + g1[0], f[1] + g1[1], f[2] + g1[2]
        p3, q3, r3 = p + hh * ap2, q + hh * aq2, r + hh * ar2
        f = coupling_terms(alpha, p3, q3, r3)
        ap3, aq3, ar3 = f[0] + g1[0], f[1] + g1[1], f[2] + g1[2]
        p4, q4, r4 = p + h * ap3, q + h * aq3, r + h * ar3
        f = coupling_terms(alpha, p4, q4, r4)
        ap4, aq4, ar4 = f[0] + g2[0], f[1] + g2[1], f[2] + g2[2]
        h6 = h / 6.0
        phi = phi + h6 * ((p + w0[0]) + 2.0 * ((p2 + w1[0]) + (p3 + w1[0])) + (p4 + w2[0]))
        theta = theta + h6 * ((q + w0[1]) + 2.0 * ((q2 + w1[1]) + (q3 + w1[1])) + (q4 + w2[1]))
        psi = psi + h6 * ((r + w0[2]) + 2.0 * ((r2 + w1[2]) + (r3 + w1[2])) + (r4 + w2[2]))
        p = p + h6 * (ap1 + 2.0 * (ap2 + ap3) + ap4)
        q = q + h6 * (aq1 + 2.0 * (aq2 + aq3) + aq4)
        r = r + h6 * (ar1 + 2.0 * (ar2 + ar3) + ar4)
    return phi, theta, psi, p, q, r


def out_of_bounds(attitude, rates, bound=D.DIVERGENCE_BOUND):
    """Return (n,) booleans: a run is non-finite or beyond ``bound`` (rad, rad/s)."""
    with np.errstate(invalid='ignore'):
        ok = (np.isfinite(attitude).all(-1) & np.isfinite(rates).all(-1)
              & (np.abs(attitude).max(-1) < bound) & (np.abs(rates).max(-1) < bound))
    return ~ok


class _PlantBase:
    """
    Shared state handling: n runs, true inertia, fault, disturbance.

    Parameters
    ----------
    model : QuadModel
        The model the true plant is scaled from.
    disturbance, fault
        Swappable parts (broadcast over runs).
    n : int
        Number of runs.
    inertia_scale : float or array (n,)
        True inertia / ``model`` inertia, per run.

    """

    def __init__(self, model: QuadModel, disturbance=None, fault=None, n=1, inertia_scale=1.0):
        self.model = model
        self.n = int(n)
        scale = np.asarray(inertia_scale, dtype=float)
        if np.any(~np.isfinite(scale)) or np.any(scale <= 0):
            raise ParameterError(f'plant.inertia_scale: expected positive values, '
                                 f'got {scale.tolist()}')
        # alpha is a ratio of inertias: a common scale leaves it unchanged.
        self.alpha = model.alpha
        self.beta = np.asarray(model.beta) / scale[..., None]
        self.disturbance = NoDisturbance() if disturbance is None else disturbance
        self.fault = NoFault() if fault is None else fault
        self.reset()

    def _vector(self, name, value, error=StateError):
        if type(value) is np.ndarray and value.shape == (self.n, 3) and value.dtype == float:
            if not np.isfinite(value).all():
                raise error(f'{name}: expected finite values, got {value.tolist()}')
            return value
        if self.n == 1 and type(value) is tuple and len(value) == 3:  # a controller's command
            if all(math.isfinite(v) for v in value):
                return np.array([value], dtype=float)
        a = np.asarray(value, dtype=float)
        try:
            a = np.broadcast_to(a, (self.n, 3)).copy()
        except ValueError:
            raise error(f'{name}: expected shape (3,) or ({self.n}, 3), got {a.shape}') from None
        if not np.all(np.isfinite(a)):
            raise error(f'{name}: expected finite values, got {a.tolist()}')
        return a

    def reset(self, attitude=None, rates=None, time=0.0):
        """Set the state (default at rest, level) and the clock (s)."""
        if isinstance(attitude, AttitudeState):
            attitude, rates = attitude.attitude, attitude.rates
        self.attitude = self._vector('attitude', 0.0 if attitude is None else attitude)
        self.rates = self._vector('rates', 0.0 if rates is None else rates)
        self.time = float(time)
        self.last_disturbance = np.zeros((self.n, 3))

    @property
    def state(self):
        """Return the state of a one-run plant as an :class:`AttitudeState`."""
        return AttitudeState(tuple(self.attitude[0].tolist()), tuple(self.rates[0].tolist()))

    def out_of_bounds(self):
        """Return (n,) booleans: which runs have diverged."""
        if self.n == 1:
            values = self.attitude[0].tolist() + self.rates[0].tolist()
            return np.array([not all(abs(v) < D.DIVERGENCE_BOUND for v in values)])  # NaN fails
        return out_of_bounds(self.attitude, self.rates)

    def _period(self, command, duration, previous):
        """Return ``(duration, command, previous)`` checked: T0 by default, finite (n, 3)."""
        duration = self.model.sample_period if duration is None else float(duration)
        u = self._vector('command', command)
        old = u if previous is None else self._vector('previous command', previous)
        if duration < 0.0 or duration != duration:
            raise ParameterError(f'duration: expected a positive time, got {duration!r}')
        return duration, u, old

    def freeze(self, runs):
        """Park diverged ``runs`` at rest (their figures are already marked diverged)."""
        self.attitude[runs], self.rates[runs] = 0.0, 0.0

    def _lumped(self, u, eff, d2):
        return (eff - u) + d2 / self.beta


class EulerPlant(_PlantBase):
    r"""
    The paper's discrete model, exactly: one :meth:`advance` per period T0.

    .. math::

        X_1(k+1) = T_0 X_2 + X_1 + D_1, \quad
        X_2(k+1) = T_0 F + X_2 + T_0\beta U + D_2,

        D_1 = T_0 d_1(t_k), \quad D_2 = T_0\beta(U_{eff} - U) + T_0 d_2(t_k)

    The step counter, not a float sum, gives :math:`t_k = k T_0`.
    """

    def reset(self, attitude=None, rates=None, time=0.0):
        """Set the state and the clock; the clock must be a multiple of T0."""
        super().reset(attitude, rates, time)
        self._k = int(round(self.time / self.model.sample_period))
        self.last_d1 = self.last_d2 = np.zeros((self.n, 3))

    def advance(self, command, duration=None, previous=None, switch=0.0):
        """Step the Euler model once; ``duration`` must be T0 (or None), no delay."""
        t0 = self.model.sample_period
        if duration is not None and abs(duration - t0) > 1e-9 * t0:
            raise ParameterError(f'duration: the Euler plant steps exactly T0 = {t0:g} s, '
                                 f'got {duration!r} (input delay needs the continuous plant)')
        if np.any(np.asarray(switch) > 0.0):
            raise ParameterError('input_delay: the euler plant has no sub-sample time '
                                 '(use plant=continuous)')
        u = self._vector('command', command)
        t = np.full(self.n, self._k * t0)
        eff = self.fault.effective(u, t)
        d1, d2 = (np.broadcast_to(d, (self.n, 3)) for d in self.disturbance.both(t))
        big_d1 = t0 * d1
        big_d2 = t0 * self.beta * (eff - u) + t0 * d2
        x2 = self.rates
        f = np.stack(coupling_terms(self.alpha, x2[:, 0], x2[:, 1], x2[:, 2]), axis=1)
        self.attitude = t0 * x2 + self.attitude + big_d1
        self.rates = t0 * f + x2 + t0 * self.beta * u + big_d2
        self.last_disturbance = self._lumped(u, eff, d2)
        self.last_d1, self.last_d2 = big_d1, big_d2  # the paper's lumped D1(k), D2(k)
        self._k += 1
        self.time = self._k * t0


class ContinuousPlant(_PlantBase):
    """
    The continuous model integrated with RK4 under a held input.

    Parameters
    ----------
    model : QuadModel
        The model the true plant is scaled from (``inertia_scale``).
    disturbance, fault
        Swappable parts; evaluated at every RK4 stage time.
    max_step : float
        Largest integration step (s); default 1 ms. A period is cut into
        equal steps of at most this; the step in which a delayed command
        switches is split at the switch, so the delay is exact.
    n, inertia_scale
        Runs and their true inertia (see :class:`_PlantBase`).

    """

    def __init__(self, model, disturbance=None, fault=None, max_step=D.INTEGRATION_STEP, n=1,
                 inertia_scale=1.0):
        self.max_step = positive('integration_step', max_step)
        super().__init__(model, disturbance, fault, n, inertia_scale)

    def _plan(self, duration, switch):
        """Return [(offset, h, old)] steps: offset/h floats or (n,), old = input is previous."""
        steps = max(1, math.ceil(duration / self.max_step - 1e-9))
        h = duration / steps
        switch = np.asarray(switch, dtype=float)
        if not np.any(switch > 0.0):
            return [(s * h, h, False) for s in range(steps)]
        plan = []
        for s in range(steps):
            a = np.clip(switch - s * h, 0.0, h)
            a = np.where(a < _TOL * h, 0.0, np.where(a > h * (1.0 - _TOL), h, a))
            if np.all(a == 0.0):
                plan.append((s * h, h, False))
            elif np.all(a == h):
                plan.append((s * h, h, True))
            else:
                if self.n == 1:
                    a = float(a.reshape(-1)[0])
                plan.append((s * h, a, True))
                plan.append((s * h + a, h - a, False))
        return plan

    def _compiled(self, duration, switch):
        """Return (steps h, stage offsets (3S, n or 1), old-input mask (3S,)), cached."""
        key = (duration, np.asarray(switch, dtype=float).tobytes())
        hit = self._plans.get(key)
        if hit is None:
            plan = self._plan(duration, switch)
            offsets = np.empty((3 * len(plan), self.n))
            for i, (offset, h, _) in enumerate(plan):
                offsets[3 * i:3 * i + 3] = (np.asarray(offset) + np.multiply.outer(
                    (0.0, 0.5, 1.0), np.broadcast_to(np.asarray(h, dtype=float), (self.n,))))
            old = np.repeat([is_old for _, _, is_old in plan], 3)
            uniform = np.all(offsets == offsets[:, :1], axis=1)
            hit = ([h for _, h, _ in plan], offsets, old if old.any() else None, uniform)
            if len(self._plans) > 64:  # the real-time loop's durations vary: keep it bounded
                self._plans.clear()
            self._plans[key] = hit
        return hit

    def _disturbance_at(self, times, uniform):
        """(d1, d2) at the stage times; rows common to every run are evaluated once."""
        if self.n == 1 or uniform.all():
            return self.disturbance.both(times[:, :1])
        compact = self.disturbance.both(times[:, :1])
        split = self.disturbance.both(times[~uniform])
        out = []
        for c, p in zip(compact, split):
            if not np.ndim(c) and not np.ndim(p):
                out.append(c)
                continue
            width = max(np.shape(c)[-1:] + np.shape(p)[-1:])
            full = np.broadcast_to(c, times.shape + (width,)).copy()
            full[~uniform] = np.broadcast_to(p, full[~uniform].shape)
            out.append(full)
        return out

    def reset(self, attitude=None, rates=None, time=0.0):
        """Set the state (default at rest, level) and the clock (s)."""
        self._plans = getattr(self, '_plans', {})
        super().reset(attitude, rates, time)

    def advance(self, command, duration=None, previous=None, switch=0.0):
        """Integrate over ``duration`` (default T0) holding ``command``."""
        duration, u, old = self._period(command, duration, previous)
        if duration == 0.0:
            return
        hs, offsets, old_mask, uniform = self._compiled(duration, switch)
        n = self.n
        # Stage times and inputs of the whole period, (3 S, n) and (3 S, n, 3): one call of
        # the fault and the disturbance per period serves every RK4 stage of every run.
        times = self.time + offsets
        inputs = u if old_mask is None else np.where(old_mask[:, None, None], old, u)
        eff = self.fault.effective(inputs, times)
        # Stage times are common to every run but in the steps a delayed command splits: the
        # disturbance (a function of time alone) is evaluated once per common stage.
        d1, d2 = self._disturbance_at(times, uniform)
        full = times.shape + (3,)
        g = self.beta * eff + d2               # the faults return (3 S, n, 3): full already
        first_eff = eff[0]
        first_d2 = d2[0] + _ZERO3 if np.ndim(d2) else np.zeros((n, 3))
        if n == 1:  # one vehicle: plain floats, several times faster than numpy on 3-vectors
            w = (d1 + np.zeros(full))[:, 0, :].tolist()
            g = g[:, 0, :].tolist()
            x = self.attitude[0].tolist() + self.rates[0].tolist()
        else:
            g, w = g.transpose(0, 2, 1), np.broadcast_to(d1, full).transpose(0, 2, 1)
            x = list(self.attitude.T) + list(self.rates.T)
        x = rk4_steps(x, self.alpha, hs, w, g)
        if n == 1:
            self.attitude = np.array([x[:3]])
            self.rates = np.array([x[3:]])
        else:
            self.attitude = np.stack(x[:3], axis=1)
            self.rates = np.stack(x[3:], axis=1)
        first = old if old_mask is not None and old_mask[0] else u
        self.last_disturbance = self._lumped(first, first_eff, first_d2)
        self.time += duration


class InputDelay:
    r"""
    An exact input delay :math:`\tau = (d + f) T_0` per run (d whole periods, 0 <= f < 1).

    :meth:`push` takes U(k) and returns ``(previous, current)``: the plant
    holds U(k-d-1) for :math:`f T_0`, then U(k-d) (``switch`` = f T0).
    Commands before the start are zero (the vehicle was at rest).
    """

    def __init__(self, delay, n=1, period=D.SAMPLE_PERIOD):
        delay = np.broadcast_to(np.asarray(delay, dtype=float), (int(n),))
        if np.any(~np.isfinite(delay)) or np.any(delay < 0):
            raise ParameterError(f'input_delay: expected non-negative values, '
                                 f'got {delay.tolist()}')
        self.whole = np.floor(delay + _TOL).astype(int)
        self.fraction = np.maximum(delay - self.whole, 0.0)
        self.switch = self.fraction * period if np.any(self.fraction > 0.0) else 0.0
        self._history = [np.zeros((int(n), 3))] * (int(self.whole.max()) + 2)
        self._runs = np.arange(int(n))
        self.active = bool(self.whole.any() or np.any(self.fraction > 0.0))

    def push(self, u):
        """Add U(k) (n, 3); return (U(k-d-1), U(k-d)) per run."""
        hist = self._history[1:] + [np.asarray(u, dtype=float)]
        self._history = hist
        if not self.whole.any():
            return hist[-2], hist[-1]
        stack = np.stack(hist)
        last = len(hist) - 1
        return (stack[last - 1 - self.whole, self._runs], stack[last - self.whole, self._runs])
