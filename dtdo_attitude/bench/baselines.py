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
from ..core.exceptions import ParameterError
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

    @property
    def cut(self):
        """
        Tell (per run, or False for all) whether the last command was cut by the controller.

        A controller that knows the rotors limits a command below each axis's own
        limit to what they deliver together; the engine counts that as a command at
        the limit. The baselines know no rotors: theirs is the engine's limit alone.
        """


def _g(value, n=None):
    """Gain as an array broadcastable to (n, 3): scalar, (3,), (n,) or (n, 3)."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 1 and n is not None and a.shape[0] == n and n != 3:
        a = a[:, None]
    return a


def _one(name, value):
    """Return the one value every run shares (a float, or equal per-run entries)."""
    values = np.unique(np.asarray(value, dtype=float))
    if values.size != 1:
        raise ParameterError(f'{name}: expected one value for every run, got {values.tolist()}')
    return float(values[0])


class BatchDtdo:
    """
    The paper's law (Table 3) for n runs, behind the batch protocol.

    It is :class:`~dtdo_attitude.core.controller.DtdoController` itself
    (:meth:`~dtdo_attitude.core.controller.DtdoController.for_runs`), measuring on
    the tick grid as the batch engine samples.

    ``a1``, ``zeta`` and ``observer_bandwidth`` may be per-run arrays (candidate tunings);
    ``angle_gain`` and ``rate_gain`` are the ``estimator.*`` gains of every run.
    """

    def __init__(self, model: QuadModel, a1=D.NODE_A1[0], zeta=D.NODE_ZETA[0], use_observer=True,
                 discretization='zoh', lag_compensation=D.LAG_COMPENSATION,
                 observer_bandwidth=D.OBSERVER_BANDWIDTH, angle_gain=1.0, rate_gain=1.0):
        self.model, self.a1, self.zeta, self.bandwidth = model, a1, zeta, observer_bandwidth
        self.gains = DtdoGains(use_observer=use_observer, discretization=discretization,
                               lag_compensation=lag_compensation,
                               # per run in for_runs; the lowest here meets the blend's check
                               observer_bandwidth=float(np.min(observer_bandwidth)),
                               angle_gain=_one('estimator.angle_gain', angle_gain),
                               rate_gain=_one('estimator.rate_gain', rate_gain))
        self.n = None

    def reset(self, n):
        """Start afresh for ``n`` runs."""
        self.n, self._k, self._measured = n, 0, None
        self.sample_instant = None
        self.ctrl = DtdoController.for_runs(self.model, self.gains, n, a1=self.a1, zeta=self.zeta,
                                            observer_bandwidth=self.bandwidth)

    def update(self, x1, x2, ref, ref_rate):
        """
        Return U(k) (paper Table 3) for tick k.

        The measurement is stamped with ``sample_instant`` (s) when the engine
        samples through an Imu stream, else with the tick; the law flies the
        state predicted from it to the tick (the node's one tick), and a sample
        already measured is not measured again.
        """
        t = self._k * self.ctrl.period_ns
        self._k += 1
        stamp = t if self.sample_instant is None else int(round(self.sample_instant * 1e9))
        if stamp != self._measured:
            self.ctrl.measure(stamp, x1, x2)
            self._measured = stamp
        return self.ctrl.command(t, ReferencePreview(ref, ref_rate))

    def applied(self, u):
        """Record the command the plant got (after the engine's limit) as flown."""
        self.ctrl.applied(u)

    @property
    def cut(self):
        """Tell, per run, whether the last command was limited (per axis or by the rotors)."""
        return self.ctrl.cut


class _Biquad:
    """
    PX4's ``math::LowPassFilter2p``: a 2nd-order Butterworth low-pass by the bilinear transform.

    Per-run cutoffs (Hz) broadcast over (n, 3); a cutoff <= 0 or >= half the
    sample rate passes the signal through, as PX4 disables the filter there.
    """

    def __init__(self, cutoff, t0):
        fc = np.asarray(cutoff, dtype=float)
        fs = 1.0 / t0
        self.on = (fc > 0.0) & (fc < 0.5 * fs)
        ohm = np.tan(math.pi * np.where(self.on, fc, 0.25 * fs) / fs)
        c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
        self.b0 = ohm * ohm / c
        self.a1 = 2.0 * (ohm * ohm - 1.0) / c
        self.a2 = (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c
        self.d1 = self.d2 = None

    def reset(self, y0):
        """Start at rest on ``y0`` (PX4's ``reset``)."""
        dc = y0 / (self.b0 * 4.0)  # delay elements of a steady input: out = 4 b0 d
        self.d1, self.d2 = dc, dc

    def step(self, u):
        """Return the filtered sample."""
        if self.d1 is None:
            self.reset(np.asarray(u, dtype=float))
        d0 = u - self.d1 * self.a1 - self.d2 * self.a2
        out = self.b0 * (d0 + 2.0 * self.d1 + self.d2)
        self.d2, self.d1 = self.d1, d0
        return np.where(self.on, out, u)


class BatchPid:
    r"""
    PX4's multicopter attitude and rate controllers, vectorized.

    Attitude P -> rate setpoint (``mc_att_control``: the reference rate fed
    forward per axis by ``ref_rate_ff``, PX4 feeds yaw only; rate limit), rate
    PID (``src/lib/rate_control``): P and feed-forward on the rate filtered by
    ``gyro_cutoff`` (``IMU_GYRO_CUTOFF``), D on the angular acceleration filtered
    by ``d_cutoff`` (``IMU_DGYRO_CUTOFF``), both PX4's 2nd-order low-pass; the
    integrator with PX4's I-factor (less gain at large rate errors), its limit
    and anti-windup that stops integrating into saturation; the yaw output
    through ``yaw_torque_cutoff`` (``MC_YAW_TQ_CUTOFF``, first order). A cutoff
    of 0 turns its filter off.

    Gains broadcast over runs and axes: ``kp_att`` (1/s), ``kp_rate``, ``ki_rate``
    (1/s and 1/s² after the inertia scaling), ``kd_rate``, ``kff_rate``,
    ``rate_limit`` (rad/s), ``command_limit`` (control units, for the
    anti-windup) and the integrator limit, per axis, as PX4 sets it
    (``MC_RR_INT_LIM`` and its siblings, default 0.3): ``integrator_fraction``
    of that axis' authority :math:`\beta_i U_{max}` (rad/s²). ``integrator_limit``
    (rad/s², per axis) overrides it; without a finite command limit it is the
    only limit. :func:`~dtdo_attitude.bench.anchors.px4_defaults` converts PX4's
    shipped parameters to these units.
    """

    cut = False  # no rotors known: only the engine's per-axis limit

    def __init__(self, model: QuadModel, kp_att=6.0, kp_rate=25.0, ki_rate=20.0, kd_rate=0.3,
                 kff_rate=0.0, rate_limit=10.0, integrator_fraction=0.3, d_cutoff=20.0,
                 command_limit=math.inf, integrator_limit=None, gyro_cutoff=0.0,
                 yaw_torque_cutoff=0.0, ref_rate_ff=1.0):
        self.model, self.t0 = model, model.sample_period
        self.beta = np.asarray(model.beta)
        self.kp_att, self.kp_rate, self.ki_rate, self.kd_rate = kp_att, kp_rate, ki_rate, kd_rate
        self.kff_rate, self.rate_limit, self.ref_rate_ff = kff_rate, rate_limit, ref_rate_ff
        if integrator_limit is None:  # a fraction of each axis' authority (rad/s²)
            frac = np.asarray(integrator_fraction, dtype=float)
            authority = self.beta * np.asarray(command_limit, dtype=float)
            integrator_limit = (frac[..., None] if frac.ndim == 1 and frac.shape[0] != 3
                                else frac) * authority
        self.i_limit = integrator_limit
        self.cutoffs = (gyro_cutoff, d_cutoff, yaw_torque_cutoff)
        self.limit = command_limit
        self.n = None

    def reset(self, n):
        """Zero the integrator and the filters."""
        self.n, self.integ, self.prev = n, np.zeros((n, 3)), None
        gyro, dgyro, yaw = self.cutoffs
        self.f_gyro, self.f_accel = _Biquad(_g(gyro, n), self.t0), _Biquad(_g(dgyro, n), self.t0)
        fc = np.asarray(_g(yaw, n), dtype=float)
        # PX4's AlphaFilter: alpha = dt / (dt + 1 / (2 pi fc)); 1 (no filter) for fc <= 0.
        tau = 1.0 / (2.0 * math.pi * np.maximum(fc, 1e-9))
        alpha = np.where(fc > 0.0, self.t0 / (self.t0 + tau), 1.0)
        self.alpha_yaw = np.broadcast_to(alpha, (n, 3))[:, 2]  # per run, the yaw axis
        self.yaw_out = None
        self.sat_hi = self.sat_lo = np.zeros((n, 3), dtype=bool)

    def update(self, x1, x2, ref, ref_rate):
        """Return U(k): attitude P -> rate setpoint -> rate PID (PX4 structure)."""
        n, t0 = self.n, self.t0
        rate_sp = _g(self.kp_att, n) * (ref[0] - x1) + _g(self.ref_rate_ff, n) * ref_rate[0]
        lim = _g(self.rate_limit, n)
        rate_sp = np.clip(rate_sp, -lim, lim)
        rate = self.f_gyro.step(x2)
        raw_d = np.zeros_like(x2) if self.prev is None else (x2 - self.prev) / t0
        self.prev = x2
        accel = self.f_accel.step(raw_d)
        err = rate_sp - rate
        # Anti-windup: no integration further into a saturated direction (PX4 rate control),
        # and the I-factor: max(0, 1 - (e / 400 deg/s)^2).
        e_i = np.where(self.sat_hi, np.minimum(err, 0.0), err)
        e_i = np.where(self.sat_lo, np.maximum(e_i, 0.0), e_i)
        i_factor = np.maximum(0.0, 1.0 - (e_i / math.radians(400.0)) ** 2)
        ilim = _g(self.i_limit, n)
        acc = (_g(self.kp_rate, n) * err + self.integ - _g(self.kd_rate, n) * accel
               + _g(self.kff_rate, n) * rate_sp)
        self.integ = np.clip(self.integ + i_factor * _g(self.ki_rate, n) * e_i * t0,
                             -ilim, ilim)
        if self.yaw_out is None:
            self.yaw_out = acc[:, 2].copy()
        self.yaw_out = self.yaw_out + self.alpha_yaw * (acc[:, 2] - self.yaw_out)
        acc = np.concatenate([acc[:, :2], self.yaw_out[:, None]], axis=1)
        return acc / self.beta

    def applied(self, u):
        """Remember which axes saturated (anti-windup)."""
        lim = np.broadcast_to(np.asarray(self.limit, dtype=float), u.shape)
        self.sat_hi, self.sat_lo = u >= lim * (1 - 1e-12), u <= -lim * (1 - 1e-12)


class BatchCrazyfliePid:
    r"""
    The Crazyflie firmware's cascaded PID (``controller_pid``), in its own units, vectorized.

    Per axis, as ``attitude_pid_controller.c`` and ``pid.c`` run it: an attitude
    PID on the error in degrees (yaw wrapped to ±180) gives the rate setpoint in
    deg/s, a rate PID on the rate error gives the output, saturated to int16;
    each PID has P, I on the integral of its error clamped to its integration
    limit, and D on the error's difference (no filter: the firmware's LPF
    defaults are off). ``ref_rate_ff`` of the reference rate (deg/s) is added
    to the rate setpoint (the firmware has none; 0 flies it so). ``unit`` (per
    axis) is the control units one output count makes on this vehicle, through
    the legacy mixer (:func:`~dtdo_attitude.bench.anchors.crazyflie_defaults`).
    """

    cut = False  # no rotors known: only the engine's per-axis limit

    def __init__(self, model: QuadModel, kp_att, ki_att, kd_att, att_i_limit, kp_rate, ki_rate,
                 kd_rate, rate_i_limit, unit, ref_rate_ff=0.0):
        self.model, self.t0 = model, model.sample_period
        self.gains = [np.asarray(v, dtype=float) for v in (
            kp_att, ki_att, kd_att, att_i_limit, kp_rate, ki_rate, kd_rate, rate_i_limit)]
        self.unit = np.asarray(unit, dtype=float)
        self.ref_rate_ff = ref_rate_ff
        self.n = None

    def reset(self, n):
        """Zero both PIDs' integrals and previous errors (``pidReset``)."""
        self.n = n
        self.state = {k: np.zeros((n, 3)) for k in ('ia', 'ea', 'ir', 'er')}

    def _pid(self, err, kp, ki, kd, i_limit, ikey, ekey):
        s = self.state
        deriv = (err - s[ekey]) / self.t0
        s[ikey] = np.clip(s[ikey] + err * self.t0, -i_limit, i_limit)
        s[ekey] = err
        return kp * err + kd * deriv + ki * s[ikey]

    def update(self, x1, x2, ref, ref_rate):
        """Return U(k) from the firmware's two PIDs (degrees in, int16 counts out)."""
        kpa, kia, kda, lia, kpr, kir, kdr, lir = self.gains
        e = np.degrees(ref[0] - x1)
        e[:, 2] = (e[:, 2] + 180.0) % 360.0 - 180.0
        rate_sp = (self._pid(e, kpa, kia, kda, lia, 'ia', 'ea')
                   + _g(self.ref_rate_ff, self.n) * np.degrees(ref_rate[0]))
        out = self._pid(rate_sp - np.degrees(x2), kpr, kir, kdr, lir, 'ir', 'er')
        return np.clip(out, -32767.0, 32767.0) * self.unit

    def applied(self, u):
        """Ignore the applied command: the firmware has no anti-windup but its I limits."""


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

    cut = False  # no rotors known: only the engine's per-axis limit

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

    cut = False  # no rotors known: only the engine's per-axis limit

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
    if name == 'pid_crazyflie':
        return BatchCrazyfliePid(model, **gains)
    raise ParameterError(f'controller: expected one of {", ".join(CONTROLLERS)}, pid_crazyflie, '
                         f'got {name!r}')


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
