r"""
The paper's discrete backstepping law with the DTDO, per axis.

.. math::

    e_1(k) = X_1(k) - X_{1d}(k), \qquad
    v_1(k) = -\frac{1}{T_0}\big(X_1 + \hat D_1 - X_{1d}(k+1) + A_1 e_1\big)

    e_2(k) = X_2(k) - v_1(k), \qquad \chi(k) = \hat v_1(k+1)

    U_j(k) = -\frac{1}{T_0 \beta_j}\big(T_0 F_j + X_{2j} + \hat D_{2j}
             - \chi_j + \zeta_j e_{2j}\big)

:math:`\chi(k)` is :math:`v_1` evaluated one step ahead with the predicted
:math:`X_1(k+1) = X_1 + T_0 X_2 + \hat D_1` and :math:`X_{1d}(k+2)`. On the
paper's Euler model the closed-loop errors obey
:math:`e_1(k+1) = T_0 e_2 - A_1 e_1 + \tilde D_1` and
:math:`e_2(k+1) = -\zeta e_2 + \tilde D_2 - \tilde\chi`: poles at
:math:`-a_{1j}` and :math:`-\zeta_j`.

Actuator lag
------------
With ``model.motor_time_constant`` :math:`\tau_m > 0` the input the vehicle
feels lags the command: :math:`x_3(k+1) = a x_3(k) + (1 - a) U_c(k)`, and over
the period it averages :math:`\bar U(k) = (1 - \gamma) U_c(k) + \gamma
x_3(k)` (:attr:`QuadModel.actuator_lag`). The law above computes the
period-average input :math:`\bar U` it needs; a third step inverts the lag,

.. math:: U_c(k) = \big(\bar U(k) - \gamma \hat x_3(k)\big) / (1 - \gamma),

with :math:`\hat x_3` propagated from the commands actually applied (an Imu
does not measure it), and the observer is fed the period-average input
:math:`\bar U` that the applied command produces. At :math:`\tau_m = 0`,
:math:`a = \gamma = 0` and this is the paper's law exactly.

Observer bandwidth (Q-filter)
-----------------------------
The exact one-step estimate differentiates the measurement, so sensor noise
reaches the command amplified by about :math:`1/T_0`. With
``observer_bandwidth`` :math:`f_q > 0` (Hz) the law uses, in the sense of the
classical disturbance observer's Q-filter, the first-order low-pass

.. math:: \bar D(k) = q \bar D(k-1) + (1 - q) \hat D(k), \qquad
          q = e^{-2\pi f_q T_0},

of both estimates: less noise, a slower answer to a fault. :math:`f_q = 0`
is the paper's estimate exactly. The stability analysis carries the filter
states.

A first-order :math:`Q` follows a fault that ramps (a motor wearing, the
paper's :math:`\mu(1 - e^{-t/\tau})`) a constant lag :math:`1/(2\pi f_q)`
behind. With ``observer_order`` 2 the law uses

.. math:: \bar D(k) = 2 L(k) - L_2(k), \qquad L_2(k) = q L_2(k-1) + (1 - q) L(k),

:math:`L` the low-pass above: :math:`Q = 2L - L^2`, whose
:math:`1 - Q = (1 - L)^2` has a double zero at :math:`z = 1`, so a ramp is
followed without a lag (the type-2 Q-filter of the classical disturbance
observer, :math:`Q(s) = (1 + 2\tau s)/(1 + \tau s)^2`), for twice the
high-frequency noise of :math:`L` at the same :math:`f_q`.

Discretizations
---------------
``euler``
    The paper's: the law runs on :math:`X_1` directly. Only stable on the
    paper's own Euler plant.
``zoh``
    The law runs on :math:`z_1 = X_1 - \tfrac{T_0}{2} X_2` and
    :math:`z_{1d} = X_{1d} - \tfrac{T_0}{2} \dot X_{1d}`. For a double
    integrator under zero-order hold :math:`z_1(k+1) = z_1 + T_0 X_2` holds
    exactly, so the paper's equations keep their poles on the sampled
    continuous plant.

References
----------
Paper, "Discrete-Time Fault-Tolerant Controller Design via Backstepping",
Table 3 (virtual control, actual control, closed-loop error dynamics).

"""

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from . import defaults as D
from .exceptions import ParameterError, StateError
from .mixer import Mixer
from .model import QuadModel
from .observer import DisturbanceObserver, propagate
from .timeline import InputTimeline
from .types import ZERO3, AttitudeState, ReferencePreview
from .parameters import DISCRETIZATIONS, checked
from .vector import clip, each

__all__ = ['DISCRETIZATIONS', 'AttitudeController', 'ControllerStatus', 'DtdoController',
           'DtdoGains']

_GAIN_PARAMETERS = (('a1', 'a1'), ('zeta', 'zeta'), ('rho', 'rho'), ('rho2', 'rho2'),
                    ('use_observer', 'use_observer'), ('discretization', 'discretization'),
                    ('command_limit', 'command_limit'), ('lag_compensation', 'lag_compensation'),
                    ('observer_bandwidth', 'observer.bandwidth'),
                    ('observer_order', 'observer.order'),
                    ('angle_gain', 'estimator.angle_gain'), ('rate_gain', 'estimator.rate_gain'))


@dataclass(frozen=True)
class DtdoGains:
    r"""
    Gains and options of the DTDO backstepping law.

    Attributes
    ----------
    a1 : tuple of float
        Diagonal of :math:`A_1`; the e1 pole per axis is at ``-a1`` (in (-1, 1)).
    zeta : tuple of float
        Diagonal of :math:`\zeta`; the e2 pole per axis is at ``-zeta``.
    rho, rho2 : float
        Observer gains of the paper (> 0; they cancel in the estimate).
    use_observer : bool
        False reproduces the paper's comparison run (:math:`\hat D = 0`).
    discretization : str
        ``euler`` (paper) or ``zoh``.
    command_limit : tuple of float
        Per-axis saturation of U (control units); 0 means no limit.
    lag_compensation : float
        Fraction in (0, 1] of ``model.motor_time_constant`` the third step
        inverts (1 = exact inversion). Less than 1 trades matched-model
        tracking for robustness to an over-estimated lag: the stability
        analysis picks it (README, "Flying real airframes").
    observer_bandwidth : float
        Cut-off (Hz, >= 0) of the low-pass Q-filter on the DTDO estimates;
        0 = the paper's exact one-step estimate (no filter).
    observer_order : int
        The Q-filter's type: 1 the low-pass :math:`L`, 2 :math:`2L - L^2`
        (follows a ramp fault without a lag).
    angle_gain, rate_gain : float
        :math:`K_1, K_2` in [0.001, 1]: how much of a measurement the DTDO takes
        (:meth:`DtdoController.measure`); 1 = the measurement itself, the paper.
        Less than 1 needs a Q-filter (``observer_bandwidth`` > 0).

    """

    a1: tuple = D.A1
    zeta: tuple = D.ZETA
    rho: float = D.RHO
    rho2: float = D.RHO2
    use_observer: bool = True
    discretization: str = D.DISCRETIZATION
    command_limit: tuple = ZERO3
    lag_compensation: float = D.LAG_COMPENSATION
    observer_bandwidth: float = D.OBSERVER_BANDWIDTH
    observer_order: int = D.OBSERVER_ORDER
    angle_gain: float = 1.0
    rate_gain: float = 1.0

    def __post_init__(self):
        for name, key in _GAIN_PARAMETERS:  # the parameter table's ranges, nowhere else
            object.__setattr__(self, name, checked(key, getattr(self, name)))
        if self.blends and self.observer_bandwidth == 0.0:
            raise ParameterError(
                f'estimator.angle_gain, estimator.rate_gain: below 1 ({self.angle_gain:g}, '
                f'{self.rate_gain:g}) need observer.bandwidth > 0 (the prediction flies the '
                f'Q-filtered estimate), got observer.bandwidth 0')

    @property
    def blends(self):
        """Tell whether the DTDO takes less than the whole measurement (a gain below 1)."""
        return self.angle_gain < 1.0 or self.rate_gain < 1.0

    def q_filter(self, sample_period):
        r"""Return the Q-filter pole :math:`q = e^{-2\pi f_q T_0}` (0: no filter)."""
        if self.observer_bandwidth == 0.0:
            return 0.0
        return math.exp(-2.0 * math.pi * self.observer_bandwidth * sample_period)


@dataclass(frozen=True)
class ControllerStatus:
    r"""
    What one :meth:`DtdoController.update` computed, for logging.

    All tuples are per axis (roll, pitch, yaw). ``tracking_error`` is
    :math:`X_1 - X_{1d}` (rad) whatever the discretization; ``e1`` is the
    law's own error (on :math:`z_1` for ``zoh``). ``d2_hat_command`` is
    :math:`\hat D_2/(T_0\beta)`, the estimate as an equivalent additive
    fault in control units. With an ``observer_bandwidth`` the estimates are
    the Q-filtered ones the law used.
    """

    tracking_error: tuple = ZERO3
    e1: tuple = ZERO3
    e2: tuple = ZERO3
    v1: tuple = ZERO3
    chi: tuple = ZERO3
    d1_hat: tuple = ZERO3
    d2_hat: tuple = ZERO3
    d2_hat_command: tuple = ZERO3
    command_raw: tuple = ZERO3
    command: tuple = ZERO3
    saturated: tuple = (False, False, False)


class AttitudeController(Protocol):
    """What the simulator, the ROS node and the benchmarks need of a controller."""

    model: QuadModel

    def update(self, state: AttitudeState, reference: ReferencePreview) -> tuple:
        """Return the command U(k) (control units) for sample k."""

    def reset(self) -> None:
        """Forget all memory (observer, integrators, filters)."""


@dataclass
class DtdoController:
    r"""
    DTDO + discrete backstepping attitude controller (the paper's scheme).

    One vehicle (3-tuples of floats) or many runs at once (arrays of runs x 3,
    :meth:`for_runs`): the same equations, written once
    (:func:`~dtdo_attitude.core.vector.each`).

    The paper's per-sample call is :meth:`update` (a measurement at the tick,
    one period after the previous one). A live loop, whose measurements come
    at the sensor's instants, calls :meth:`measure` for each measurement and
    :meth:`command` once per tick: the state at the tick is predicted from the
    newest measurement with the model, the commands actually flown
    (:class:`~dtdo_attitude.core.timeline.InputTimeline`) and the disturbance
    estimate, so a tick without a new sample is no special case.

    Parameters
    ----------
    model : QuadModel
        The controller's model (its ``sample_period`` is :math:`T_0`).
    gains : DtdoGains
        Gains and options.
    runs : int
        0 for one vehicle; n for n runs (:meth:`for_runs`).

    Examples
    --------
    >>> ctrl = DtdoController(QuadModel(), DtdoGains())
    >>> u = ctrl.update(AttitudeState(), ReferencePreview.hold((0.1, 0.0, 0.0)))

    """

    model: QuadModel = field(default_factory=QuadModel)
    gains: DtdoGains = field(default_factory=DtdoGains)
    runs: int = 0

    def __post_init__(self):
        self._zero = np.zeros((self.runs, 3)) if self.runs else ZERO3
        self._beta = self.model.beta_array if self.runs else self.model.beta
        self.observer = DisturbanceObserver(self.model, self.gains.rho, self.gains.rho2)
        rotors = self.model.rotors
        self._mixer = None if rotors is None else Mixer(rotors)
        self.timeline = InputTimeline(0.0, self._zero)
        self.set_gains(self.gains)
        self.reset()

    @classmethod
    def for_runs(cls, model, gains, runs, **per_run):
        r"""
        Return a controller of ``runs`` vehicles; ``per_run`` gains override ``gains``.

        ``a1``, ``zeta`` (a float, (3,), (runs,) or (runs, 3)) and
        ``observer_bandwidth`` ((runs,)) may differ between runs: one batch
        then holds many candidate tunings. They are checked as ``gains`` are.
        """
        ctrl = cls(model, gains, runs)
        for name in ('a1', 'zeta'):
            if name in per_run:
                value = np.asarray(per_run[name], dtype=float)
                if value.ndim == 1 and value.shape[0] == runs and runs != 3:
                    value = value[:, None]  # one value per run, every axis
                value = np.broadcast_to(value, (runs, 3))
                for row in value:
                    checked(name, row)
                setattr(ctrl, '_' + name, value)
        if 'observer_bandwidth' in per_run:
            bw = np.broadcast_to(np.asarray(per_run['observer_bandwidth'], dtype=float), (runs,))
            for v in bw:
                checked('observer.bandwidth', v)
            ctrl._bandwidth = bw[:, None]
        return ctrl

    def reset(self, warm=False):
        """
        Forget the observer memory, the Q-filter, the commands flown and the time.

        ``warm`` keeps the disturbance estimate (the Q-filter's too) and the
        commands flown, and forgets only the last measurement: across a short gap
        in the measurements a fault does not go away, and a cold start would fly
        without its estimate until the observer has two samples again.
        """
        self.observer.reset(warm)
        self._tick = None
        if warm:
            return
        self.timeline.reset()
        self.estimate = (self._zero, self._zero)  # (D1_hat, D2_hat) the law uses (Q-filtered)
        self._filtered = None
        self.status = ControllerStatus()

    def set_gains(self, gains: DtdoGains):
        """Swap gains on the fly; the observer memory and the commands flown are kept."""
        self.gains = gains
        arrays = self.runs > 0
        self._a1 = np.array(gains.a1) if arrays else gains.a1
        self._zeta = np.array(gains.zeta) if arrays else gains.zeta
        self._bandwidth = gains.observer_bandwidth
        self._order = gains.observer_order
        # What the vehicle felt is the model's physics (its whole lag); the law inverts only
        # lag_compensation of it, the robustness choice (a smaller gamma).
        self._gamma = self.model.actuator_lag(gains.lag_compensation)[1]
        self.timeline.tau = self.model.motor_time_constant
        self.observer.rho, self.observer.rho2 = gains.rho, gains.rho2
        self.observer.zoh = gains.discretization == 'zoh'
        self._c = 0.5 * self.model.sample_period if self.observer.zoh else 0.0
        self._limit = gains.command_limit
        self._delay_ns = int(round(self.model.input_delay * 1e9))

    @property
    def period_ns(self):
        """Return :math:`T_0` in integer nanoseconds."""
        return int(round(self.model.sample_period * 1e9))

    # The observer ----------------------------------------------------------------------
    def measure(self, t_ns, attitude, rates):
        r"""
        Take one measurement (:math:`X_1`, :math:`X_2` at ``t_ns``): the DTDO step.

        The estimate is the paper's over the true interval since the previous
        measurement (:class:`~dtdo_attitude.core.observer.DisturbanceObserver`),
        low-passed by the Q-filter with its pole over that interval.

        With gains :math:`K_1, K_2 < 1` (``angle_gain``, ``rate_gain``) the DTDO
        takes a blend of the measurement :math:`Y_i` and the state :math:`P_i`
        predicted for its instant from the previous one (:meth:`predict`: the
        model, the commands flown and the estimate), a steady-state Kalman
        correction:

        .. math:: X_i = P_i + K_i (Y_i - P_i), \qquad i = 1, 2.

        Measurement noise then reaches the estimate and the law :math:`K_i`
        times, and what the model does not know reaches the estimate over a few
        samples instead of one; the estimate stays unbiased (a constant
        disturbance still leaves no error). The stability analysis reads the
        blend off this method as it reads the rest.

        Raises
        ------
        StateError
            If a value is not finite (nothing reaches the observer).

        """
        if self.runs:  # the batch engine freezes the runs that diverge
            x1, x2 = np.asarray(attitude, dtype=float), np.asarray(rates, dtype=float)
            finite = True
        else:
            x1, x2 = tuple(map(float, attitude)), tuple(map(float, rates))
            finite = all(map(math.isfinite, x1 + x2))
        if not finite:
            raise StateError(f'controller input: expected finite state, got '
                             f'attitude={list(np.ravel(attitude))}, rates={list(np.ravel(rates))}')
        last = self.observer.last
        if last is not None and self.gains.blends:
            p1, p2 = self.predict(t_ns)
            x1 = each(_blend, p1, x1, self.gains.angle_gain)
            x2 = each(_blend, p2, x2, self.gains.rate_gain)
        d1, d2 = self.observer.update(t_ns, x1, x2, self.timeline)
        bw = self._bandwidth
        if last is None and self._filtered is not None:  # primed after a warm reset
            d1, d2 = _q_output(self._filtered)
        elif last is not None and (np.any(bw) if self.runs else bw):  # the Q-filter
            span = (int(t_ns) - last[0]) * 1e-9
            q = np.exp(-2.0 * np.pi * bw * span) if self.runs else \
                math.exp(-2.0 * math.pi * bw * span)
            self._filtered = _q_filter(self._filtered, d1, d2, q, self._order, self._zero)
            d1, d2 = _q_output(self._filtered)
        self.estimate = (d1, d2)

    def predict(self, t_ns):
        r"""
        Return the state :math:`(X_1, X_2)` at ``t_ns`` predicted from the newest measurement.

        The model, the commands flown and the disturbance estimate
        (:func:`~dtdo_attitude.core.observer.propagate`); None before the first
        measurement.
        """
        last = self.observer.last
        if last is None:
            return None
        t_m, x1, x2 = last
        if int(t_ns) <= t_m:
            return x1, x2
        d1, d2 = each(_rates, *self.estimate, 1.0 / self.model.sample_period) \
            if self.gains.use_observer else (0.0, 0.0)
        return propagate(self.model, x1, x2, t_m, t_ns, self.timeline, d1, d2,
                         zoh=self.observer.zoh)

    # The law ---------------------------------------------------------------------------
    def command(self, t_ns, reference):
        r"""
        Return the command :math:`U(k)` for the tick at ``t_ns`` (control units).

        The state is the one predicted for the instant the command starts to act
        (``t_ns`` plus the model's input delay); the command, after saturation,
        is recorded as flown from then on.

        Raises
        ------
        StateError
            Before the first measurement, or on a non-finite reference.

        """
        t_act = int(t_ns) + self._delay_ns
        state = self.predict(t_act)
        if state is None:
            raise StateError('controller: no measurement yet')
        (r0, r1, r2), (q0, q1, q2) = reference.angles, reference.rates
        if not self.runs and not all(map(math.isfinite, r0 + r1 + r2 + q0 + q1 + q2)):
            raise StateError(f'controller input: expected finite state and reference, '
                             f'got reference={[list(r) for r in reference.angles]}')
        x1, x2 = state
        d1, d2 = self.estimate if self.gains.use_observer else (0.0, 0.0)
        t0 = self.model.sample_period
        u, e1, e2, v1, chi = each(law, x1, x2, self.model.coupling(x2), d1, d2, r0, r1, r2,
                                  q0, q1, q2, self._c, t0, self._beta, self._a1, self._zeta)
        if self._gamma:  # invert the actuator lag: the period average becomes u
            u = each(_invert_lag, u, self.timeline.lagged(t_act), self._gamma)
        out = clip(u, self._limit)
        if self._mixer is not None:  # what the rotors deliver together, not each axis alone
            out = self.deliverable(out, x1)
        self.timeline.apply(t_act, out)
        self._tick = int(t_ns)
        if self.runs:
            self.cut = np.any(out != u, axis=1)  # limited, per axis or by the rotors together
            return out
        est1, est2 = self.estimate
        self.status = ControllerStatus(
            tracking_error=tuple(x1[j] - r0[j] for j in range(3)), e1=e1, e2=e2, v1=v1,
            chi=chi, d1_hat=est1, d2_hat=est2,
            d2_hat_command=tuple(est2[j] / (t0 * self._beta[j]) for j in range(3)),
            command_raw=u, command=out, saturated=tuple(a != b for a, b in zip(out, u)))
        return out

    def deliverable(self, command, attitude):
        """
        Return the part of ``command`` (control units) the rotors deliver at ``attitude``.

        ``command`` itself without ``model.rotors``, or where no rotor saturates
        (:meth:`~dtdo_attitude.core.mixer.Mixer.deliverable`; the hover demand
        from the attitude's roll and pitch).
        """
        if self._mixer is None:
            return command
        m = self.model
        if self.runs:
            per_unit = np.array([m.arm_length, m.arm_length, 1.0])
            command = np.asarray(command, dtype=float)
            got, whole = self._mixer.deliverable_array(command * per_unit,
                                                       np.asarray(attitude, dtype=float))
            return np.where(whole[:, None], command, got / per_unit)  # exact where whole
        moment = m.torque(command)
        got = self._mixer.deliverable(moment, attitude[0], attitude[1])
        return command if got == moment else m.command_from_torque(got)

    def applied(self, command):
        """Record that the last tick's command was flown as ``command`` (after a limit outside)."""
        if self._tick is not None:
            self.timeline.apply(self._tick + self._delay_ns, command)

    def update(self, state: AttitudeState, reference: ReferencePreview, t_ns=None):
        """
        Return U(k) for the measured ``state`` and the reference preview (the paper's call).

        The measurement is taken at the tick ``t_ns``, by default one period after
        the previous tick: the paper's loop, exactly.

        Raises
        ------
        StateError
            If the state or the reference has a non-finite entry.

        """
        if t_ns is None:
            t_ns = 0 if self._tick is None else self._tick + self.period_ns
        self.measure(t_ns, state.attitude, state.rates)
        return self.command(t_ns, reference)


def _low_pass(f1, f2, d1, d2, q):
    return q * f1 + (1.0 - q) * d1, q * f2 + (1.0 - q) * d2


def _q_filter(state, d1, d2, q, order, zero):
    """
    Return the Q-filter's state after the estimates ``d1, d2``.

    ``(L1, L2)``, with order 2 ``(L1, L2, M1, M2)`` (M the low-pass of L). A
    first-order state entering order 2 (gains swapped on the fly) starts M at L, so
    the output does not jump.
    """
    if state is None:
        state = (zero,) * (2 * order)
    elif order == 2 and len(state) == 2:
        state = state + state
    f1, f2 = each(_low_pass, state[0], state[1], d1, d2, q)
    if order == 1:
        return f1, f2
    return (f1, f2) + each(_low_pass, state[2], state[3], f1, f2, q)


def _q_output(state):
    """Return the estimates the law uses from the Q-filter's state (2 L - M with order 2)."""
    if len(state) == 2:
        return state
    return each(_ramp_follow, *state)


def _ramp_follow(f1, f2, g1, g2):
    return 2.0 * f1 - g1, 2.0 * f2 - g2


def _blend(predicted, measured, gain):
    return predicted + gain * (measured - predicted)


def _rates(d1, d2, per_second):
    return d1 * per_second, d2 * per_second


def _invert_lag(u, x3, gamma):
    return (u - gamma * x3) / (1.0 - gamma)


def law(x1, x2, f, d1, d2, r0, r1, r2, q0, q1, q2, c, t0, beta, a1, zeta):
    r"""
    Compute the paper's backstepping control of Table 3, for one axis or arrays of runs.

    ``x1, x2`` the state, ``f`` the coupling :math:`F`, ``d1, d2`` the DTDO
    estimates, ``r0, r1, r2`` the reference at k, k+1, k+2 and ``q0, q1, q2``
    its rates; ``c`` is :math:`T_0/2` for ``zoh`` (the law runs on
    :math:`z = X_1 - c X_2`, :math:`z_d = X_{1d} - c \dot X_{1d}`) and 0 for
    ``euler``. Returns :math:`(U, e_1, e_2, v_1, \chi)`.

    .. math::

        e_1 = z - z_d(k), \quad v_1 = -(z + \hat D_1 - z_d(k+1) + A_1 e_1)/T_0,

        \chi = -(\hat z(k+1) + \hat D_1 - z_d(k+2) + A_1(\hat z(k+1) - z_d(k+1)))/T_0,
        \quad \hat z(k+1) = z + T_0 X_2 + \hat D_1,

        e_2 = X_2 - v_1, \quad U = -(T_0 F + X_2 + \hat D_2 - \chi + \zeta e_2)/(T_0 \beta)

    References
    ----------
    Paper, Table 3 (virtual control, actual control).

    """
    z = x1 - c * x2
    zd0, zd1, zd2 = r0 - c * q0, r1 - c * q1, r2 - c * q2
    e1 = z - zd0                                                # e1(k)
    v1 = -(z + d1 - zd1 + a1 * e1) / t0                         # v1(k)
    zp = z + t0 * x2 + d1                                       # predicted X1(k+1)
    chi = -(zp + d1 - zd2 + a1 * (zp - zd1)) / t0               # chi(k) = v1_hat(k+1)
    e2 = x2 - v1                                                # e2(k)
    u = -(t0 * f + x2 + d2 - chi + zeta * e2) / (t0 * beta)     # U_j(k)
    return u, e1, e2, v1, chi
