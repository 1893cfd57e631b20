r"""
Controllers batched over runs: the DTDO law and the baselines people fly today.

Every controller here follows :class:`BatchController`: ``reset(n)`` for n
runs, then ``update(x1, x2, ref, ref_rate)`` with arrays of shape (n, 3)
(and the preview ``ref``/``ref_rate`` of shape (3, n, 3) for samples k, k+1,
k+2) returning U (n, 3) in control units, and ``applied(u)`` telling the
controller the command after saturation. Gains are arrays broadcast over
runs, so one batch can hold many candidate tunings. :class:`ScalarAdapter`
turns any of them into the single-vehicle
:class:`~dtdo_attitude.controller.AttitudeController` protocol.

- ``dtdo`` / ``dtdo_none``: the paper's law (``zoh``), with / without DTDO.
- ``pid``: the PX4 multicopter structure: P on attitude -> rate setpoint
  (feed-forward of the reference rate, rate limit), rate PID with D on the
  filtered measurement, feed-forward, integrator limit and anti-windup that
  stops integrating into saturation.
- ``indi``: incremental nonlinear dynamic inversion (Smeur et al. 2016):
  attitude P -> rate P -> angular-acceleration command, increment on a
  filtered angular-acceleration estimate, the same filter on the input.
- ``ladrc``: linear ADRC (Gao 2003): third-order ESO per axis with observer
  bandwidth :math:`\omega_o` and a PD on the estimate with :math:`\omega_c`.

References
----------
Paper, Table 3 (the DTDO law); PX4 ``mc_att_control``/``mc_rate_control``;
E. Smeur, Q. Chu, G. de Croon, "Adaptive incremental nonlinear dynamic
inversion for attitude control of micro air vehicles", JGCD 2016;
Z. Gao, "Scaling and bandwidth-parameterization based controller tuning", ACC 2003.

"""

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..core import defaults as D
from ..core.controller import DtdoController, DtdoGains
from ..core.model import QuadModel
from ..core.types import AttitudeState, ReferencePreview

CONTROLLERS = ('dtdo', 'dtdo_none', 'pid', 'indi', 'ladrc')


class BatchController(Protocol):
    """A controller for n runs at once."""

    def reset(self, n: int) -> None:
        """Forget all memory; prepare for ``n`` runs."""

    def update(self, x1, x2, ref, ref_rate):
        """Return U (n, 3) from the measured state and the reference preview."""

    def applied(self, u) -> None:
        """Report the command actually sent, after saturation."""


def _g(value, n=None):
    """Gain as an array broadcastable to (n, 3): scalar, (3,), (n,) or (n, 3)."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 1 and n is not None and a.shape[0] == n and n != 3:
        a = a[:, None]
    return a


class BatchDtdo:
    """
    The paper's law (Table 3) for n runs, behind the batch protocol.

    It is :class:`~dtdo_attitude.core.controller.DtdoController` itself
    (:meth:`~dtdo_attitude.core.controller.DtdoController.for_runs`), measuring on
    the tick grid as the batch engine samples.

    ``a1``, ``zeta`` and ``observer_bandwidth`` may be per-run arrays (candidate tunings).
    """

    def __init__(self, model: QuadModel, a1=D.NODE_A1[0], zeta=D.NODE_ZETA[0], use_observer=True,
                 discretization='zoh', lag_compensation=D.LAG_COMPENSATION,
                 observer_bandwidth=D.OBSERVER_BANDWIDTH):
        self.model, self.a1, self.zeta, self.bandwidth = model, a1, zeta, observer_bandwidth
        self.gains = DtdoGains(use_observer=use_observer, discretization=discretization,
                               lag_compensation=lag_compensation)
        self.n = None

    def reset(self, n):
        """Start afresh for ``n`` runs."""
        self.n, self._k = n, 0
        self.ctrl = DtdoController.for_runs(self.model, self.gains, n, a1=self.a1, zeta=self.zeta,
                                            observer_bandwidth=self.bandwidth)

    def update(self, x1, x2, ref, ref_rate):
        """Return U(k) (paper Table 3) for the measurement at tick k."""
        t = self._k * self.ctrl.period_ns
        self._k += 1
        self.ctrl.measure(t, x1, x2)
        return self.ctrl.command(t, ReferencePreview(ref, ref_rate))

    def applied(self, u):
        """Record the command the plant got (after the engine's limit) as flown."""
        self.ctrl.applied(u)


class BatchPid:
    r"""
    PX4-structured cascaded P / PID attitude controller, vectorized.

    Parameters (broadcast over runs): ``kp_att`` (1/s), ``kp_rate``, ``ki_rate``
    (1/s² and 1/s³ after the inertia scaling), ``kd_rate``, ``kff_rate``,
    ``rate_limit`` (rad/s), ``d_cutoff`` (Hz), ``command_limit`` (control units,
    for the anti-windup) and the integrator limit, per axis, as PX4 sets it
    (``MC_ROLLRATE_INT_LIM`` and its siblings, default 0.3): ``integrator_fraction``
    of that axis' authority :math:`\beta_i U_{max}` (rad/s²). ``integrator_limit``
    (rad/s², every axis) overrides it; without a finite command limit it is the
    only limit.
    """

    def __init__(self, model: QuadModel, kp_att=6.0, kp_rate=25.0, ki_rate=20.0, kd_rate=0.3,
                 kff_rate=0.0, rate_limit=10.0, integrator_fraction=0.3, d_cutoff=30.0,
                 command_limit=math.inf, integrator_limit=None):
        self.model, self.t0 = model, model.sample_period
        self.beta = np.asarray(model.beta)
        self.kp_att, self.kp_rate, self.ki_rate, self.kd_rate = kp_att, kp_rate, ki_rate, kd_rate
        self.kff_rate, self.rate_limit = kff_rate, rate_limit
        if integrator_limit is None:  # a fraction of each axis' authority (rad/s²)
            frac = np.asarray(integrator_fraction, dtype=float)
            authority = self.beta * np.asarray(command_limit, dtype=float)
            integrator_limit = (frac[..., None] if frac.ndim == 1 and frac.shape[0] != 3
                                else frac) * authority
        self.i_limit = integrator_limit
        self.alpha_d = 1.0 - math.exp(-2.0 * math.pi * d_cutoff * self.t0)
        self.limit = command_limit
        self.n = None

    def reset(self, n):
        """Zero the integrator and the derivative filter."""
        self.n, self.integ, self.prev, self.dfilt = n, np.zeros((n, 3)), None, np.zeros((n, 3))
        self.sat_hi = self.sat_lo = np.zeros((n, 3), dtype=bool)

    def update(self, x1, x2, ref, ref_rate):
        """Return U(k): attitude P -> rate setpoint -> rate PID (PX4 structure)."""
        n, t0 = self.n, self.t0
        rate_sp = _g(self.kp_att, n) * (ref[0] - x1) + ref_rate[0]
        lim = _g(self.rate_limit, n)
        rate_sp = np.clip(rate_sp, -lim, lim)
        err = rate_sp - x2
        raw_d = np.zeros_like(x2) if self.prev is None else (x2 - self.prev) / t0
        self.prev = x2
        self.dfilt = self.dfilt + self.alpha_d * (raw_d - self.dfilt)   # D on the measurement
        # Anti-windup: no integration further into a saturated direction (PX4 rate control).
        grow = ~((self.sat_hi & (err > 0)) | (self.sat_lo & (err < 0)))
        ilim = _g(self.i_limit, n)
        self.integ = np.clip(self.integ + np.where(grow, _g(self.ki_rate, n) * err * t0, 0.0),
                             -ilim, ilim)
        acc = (_g(self.kp_rate, n) * err + self.integ - _g(self.kd_rate, n) * self.dfilt
               + _g(self.kff_rate, n) * rate_sp)
        return acc / self.beta

    def applied(self, u):
        """Remember which axes saturated (anti-windup)."""
        lim = np.broadcast_to(np.asarray(self.limit, dtype=float), u.shape)
        self.sat_hi, self.sat_lo = u >= lim * (1 - 1e-12), u <= -lim * (1 - 1e-12)


class _SecondOrderFilter:
    """Discrete 2nd-order low-pass (ZOH of w²/(s² + 2 z w s + w²)); output and its rate."""

    def __init__(self, cutoff, t0, damping=0.7071):
        w = np.asarray(cutoff, dtype=float)
        self.t0, self.w, self.z = t0, w, damping

    def reset(self, y0):
        self.y, self.yd = y0.copy(), np.zeros_like(y0)

    def step(self, u):
        # Semi-implicit Euler at T0 of y'' = w² (u - y) - 2 z w y' (stable for w T0 < ~1.4).
        w, t0 = self.w, self.t0
        self.yd = self.yd + t0 * (w * w * (u - self.y) - 2.0 * self.z * w * self.yd)
        self.y = self.y + t0 * self.yd
        return self.y, self.yd


class BatchIndi:
    """
    INDI attitude control: attitude P -> rate P -> angular acceleration, incremental input.

    ``kp_att`` (1/s), ``kp_rate`` (1/s), ``cutoff`` (rad/s) of the 2nd-order
    filter applied to the rates (giving the angular-acceleration estimate) and,
    identically, to the input the actuators deliver (Smeur et al.): the applied
    command passes first through the actuator model, the first-order lag of the
    model's ``motor_time_constant`` (none for instant actuators), so that the
    increment is taken against the torque the rotors produce at that moment.
    """

    def __init__(self, model: QuadModel, kp_att=8.0, kp_rate=30.0, cutoff=60.0):
        self.model, self.t0 = model, model.sample_period
        self.beta = np.asarray(model.beta)
        self.kp_att, self.kp_rate, self.cutoff = kp_att, kp_rate, cutoff
        self.lag = model.actuator_lag(1.0)[0]  # exp(-T0/tau_m), 0 for instant actuators
        self.n = None

    def reset(self, n):
        """Reset both filters."""
        self.n = n
        cut = _g(self.cutoff, n)
        self.f_rate = _SecondOrderFilter(cut, self.t0)
        self.f_input = _SecondOrderFilter(cut, self.t0)
        self.f_input.reset(np.zeros((n, 3)))
        self.actuator = np.zeros((n, 3))
        self.started = False

    def update(self, x1, x2, ref, ref_rate):
        """Return U(k) = U_f + (nu - omega_dot_f) / beta."""
        n = self.n
        if not self.started:
            self.f_rate.reset(x2)
            self.started = True
        _, omega_dot = self.f_rate.step(x2)
        rate_sp = _g(self.kp_att, n) * (ref[0] - x1) + ref_rate[0]
        ref_acc = (ref_rate[1] - ref_rate[0]) / self.t0
        nu = _g(self.kp_rate, n) * (rate_sp - x2) + ref_acc
        return self.f_input.y + (nu - omega_dot) / self.beta

    def applied(self, u):
        """Pass the applied command through the actuator model, then the rates' filter."""
        self.actuator = self.lag * self.actuator + (1.0 - self.lag) * u
        self.f_input.step(self.actuator)


class BatchLadrc:
    r"""
    Linear ADRC per axis: controller bandwidth ``omega_c`` (rad/s), ESO bandwidth k·omega_c.

    ESO (Euler at T0) on :math:`\ddot y = f + b_0 u` with :math:`b_0 = \beta`:
    :math:`L = (3\omega_o, 3\omega_o^2, \omega_o^3)`; law
    :math:`u = (\omega_c^2 (r - z_1) + 2\omega_c(\dot r - z_2) - z_3 + \ddot r)/b_0`.
    Gao's bandwidth parametrisation puts the observer 3-10x faster than the
    controller: :math:`\omega_o = k\,\omega_c`, ``observer_ratio`` k (default 5).
    ``omega_o`` (rad/s) given explicitly overrides the ratio.
    """

    def __init__(self, model: QuadModel, omega_c=12.0, observer_ratio=5.0, omega_o=None):
        self.model, self.t0 = model, model.sample_period
        self.b0 = np.asarray(model.beta)
        self.omega_c = omega_c
        self.omega_o = (np.asarray(observer_ratio) * np.asarray(omega_c) if omega_o is None
                        else omega_o)
        self.n = None

    def reset(self, n):
        """Empty the observer."""
        self.n, self.z = n, None

    def update(self, x1, x2, ref, ref_rate):
        """Return U(k) from the ESO state."""
        n, t0 = self.n, self.t0
        if self.z is None:
            self.z = [x1.copy(), x2.copy(), np.zeros_like(x1)]
        wc = _g(self.omega_c, n)
        z1, z2, z3 = self.z
        ref_acc = (ref_rate[1] - ref_rate[0]) / t0
        u = (wc * wc * (ref[0] - z1) + 2.0 * wc * (ref_rate[0] - z2) - z3 + ref_acc) / self.b0
        self._y = x1
        return u

    def applied(self, u):
        """Advance the ESO with the measurement and the applied command."""
        wo, t0 = _g(self.omega_o, self.n), self.t0
        z1, z2, z3 = self.z
        e = self._y - z1
        self.z = [z1 + t0 * (z2 + 3.0 * wo * e),
                  z2 + t0 * (z3 + self.b0 * u + 3.0 * wo * wo * e),
                  z3 + t0 * (wo ** 3 * e)]


def make(name, model, gains=None, command_limit=math.inf):
    """Build controller ``name`` of :data:`CONTROLLERS` with ``gains`` (a mapping)."""
    gains = dict(gains or {})
    if name == 'dtdo':
        return BatchDtdo(model, use_observer=True, **gains)
    if name == 'dtdo_none':
        return BatchDtdo(model, use_observer=False, **gains)
    if name == 'pid':
        return BatchPid(model, command_limit=command_limit, **gains)
    if name == 'indi':
        return BatchIndi(model, **gains)
    if name == 'ladrc':
        return BatchLadrc(model, **gains)
    from ..core.exceptions import ParameterError
    raise ParameterError(f'controller: expected one of {", ".join(CONTROLLERS)}, got {name!r}')


@dataclass
class ScalarAdapter:
    """Run a :class:`BatchController` as a single-vehicle ``AttitudeController``."""

    inner: object
    model: QuadModel
    command_limit: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        self.inner.reset(1)

    def reset(self):
        """Reset the inner controller."""
        self.inner.reset(1)

    def update(self, state: AttitudeState, reference: ReferencePreview):
        """Return U(k) as a 3-tuple; saturation as in the DTDO controller."""
        x1 = np.asarray(state.attitude, dtype=float)[None]
        x2 = np.asarray(state.rates, dtype=float)[None]
        ref = np.asarray(reference.angles, dtype=float)[:, None, :]
        rate = np.asarray(reference.rates, dtype=float)[:, None, :]
        u = self.inner.update(x1, x2, ref, rate)
        lim = np.asarray(self.command_limit, dtype=float)
        u = np.where(lim > 0, np.clip(u, -np.where(lim > 0, lim, np.inf),
                                      np.where(lim > 0, lim, np.inf)), u)
        self.inner.applied(u)
        return tuple(float(v) for v in u[0])
