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

from . import defaults as D
from .exceptions import ParameterError, StateError
from .model import QuadModel
from .observer import DisturbanceObserver
from .types import ZERO3, AttitudeState, ReferencePreview
from .validation import choice, positive, positive_vector, vector_in

__all__ = ['DISCRETIZATIONS', 'AttitudeController', 'ControllerStatus', 'DtdoController',
           'DtdoGains']

DISCRETIZATIONS = ('euler', 'zoh')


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

    def __post_init__(self):
        object.__setattr__(self, 'a1', vector_in('a1', self.a1, -1.0, 1.0))
        object.__setattr__(self, 'zeta', vector_in('zeta', self.zeta, -1.0, 1.0))
        object.__setattr__(self, 'rho', positive('rho', self.rho))
        object.__setattr__(self, 'rho2', positive('rho2', self.rho2))
        object.__setattr__(self, 'use_observer', bool(self.use_observer))
        choice('discretization', self.discretization, DISCRETIZATIONS)
        object.__setattr__(self, 'command_limit',
                           positive_vector('command_limit', self.command_limit, allow_zero=True))
        kappa = positive('lag_compensation', self.lag_compensation)
        if kappa > 1.0:
            raise ParameterError(f'lag_compensation: expected a fraction in (0, 1], got {kappa!r}')
        object.__setattr__(self, 'lag_compensation', kappa)
        object.__setattr__(self, 'observer_bandwidth',
                           positive('observer.bandwidth', self.observer_bandwidth,
                                    allow_zero=True))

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
    """
    DTDO + discrete backstepping attitude controller (the paper's scheme).

    Parameters
    ----------
    model : QuadModel
        The controller's model (its ``sample_period`` is :math:`T_0`).
    gains : DtdoGains
        Gains and options.

    Examples
    --------
    >>> ctrl = DtdoController(QuadModel(), DtdoGains())
    >>> u = ctrl.update(AttitudeState(), ReferencePreview.hold((0.1, 0.0, 0.0)))

    """

    model: QuadModel = field(default_factory=QuadModel)
    gains: DtdoGains = field(default_factory=DtdoGains)

    def __post_init__(self):
        self.observer = DisturbanceObserver(self.model, self.gains.rho, self.gains.rho2)
        self._lag, self._gamma = self.model.actuator_lag(self.gains.lag_compensation)
        self._q = self.gains.q_filter(self.model.sample_period)
        self.reset()

    def reset(self):
        """Reset the observer memory, the Q-filter and the actuator-state estimate."""
        self.observer.reset()
        self.actuator_state = ZERO3
        self.filtered_estimate = (ZERO3, ZERO3)
        self.status = ControllerStatus()

    def set_gains(self, gains: DtdoGains):
        """Swap gains on the fly; the observer and Q-filter memory are kept (rho cancels)."""
        self.gains = gains
        self._lag, self._gamma = self.model.actuator_lag(gains.lag_compensation)
        self._q = gains.q_filter(self.model.sample_period)
        self.observer.rho = gains.rho
        self.observer.rho2 = gains.rho2

    def coast(self, command):
        r"""
        Advance one period without a measurement, the plant flying ``command``.

        A tick that finds no new sample repeats the last command; this keeps the
        observer's memory in step with the plant instead of restarting it. The
        state the observer would have measured is predicted from its memory and
        its last estimate, and the memory of the next period is formed from that
        prediction and the command the plant really got:

        .. math::

            \hat X(k) = M(k) + \hat D(k-1), \qquad
            M(k+1) = \mathcal{M}(\hat X(k), U(k-1))

        with :math:`\mathcal{M}` the observer's own one-step model (Table 2). The
        next measured sample is then compared against a two-step prediction, and
        the disturbance estimate (a fault's, say) carries across the gap: with a
        constant disturbance it is exact, and a reset would instead fly a period
        without it. The actuator-state estimate is propagated with ``command``
        too. Before the first sample there is nothing to carry: a no-op.

        Parameters
        ----------
        command : sequence of 3 float
            The command the plant flew over the period (control units, after
            saturation): normally the last :meth:`update`'s.

        References
        ----------
        Paper, Table 2 (the observer's update), applied to a predicted sample.

        """
        memory = self.observer.memory
        if memory is None:
            return
        u = tuple(float(v) for v in command)
        if len(u) != 3 or not all(math.isfinite(v) for v in u):
            raise StateError(f'coast: expected 3 finite command values, got {list(command)}')
        st = self.observer.status
        z = tuple(memory[0][j] + st.d1_hat[j] for j in range(3))
        x2 = tuple(memory[1][j] + st.d2_hat[j] for j in range(3))
        self.observer.advance(z, x2, self._actuate(u))

    def _actuate(self, command):
        """Return the input the vehicle feels over a period of ``command``; step ``x3`` on."""
        gamma = self._gamma
        if not gamma:
            return command
        x3, lag = self.actuator_state, self._lag
        self.actuator_state = tuple(lag * x3[j] + (1.0 - lag) * command[j] for j in range(3))
        return tuple((1.0 - gamma) * command[j] + gamma * x3[j] for j in range(3))

    def update(self, state: AttitudeState, reference: ReferencePreview):
        """
        Return U(k) for the measured ``state`` and the reference preview.

        Raises
        ------
        StateError
            If the state or the reference has a non-finite entry.

        """
        x1, x2 = state.attitude, state.rates
        ref, rref = reference.angles, reference.rates
        for v in (*x1, *x2, *ref[0], *ref[1], *ref[2]):
            if not math.isfinite(v):
                raise StateError(f'controller input: expected finite state and reference, '
                                 f'got attitude={list(x1)}, rates={list(x2)}, '
                                 f'reference={[list(r) for r in ref]}')
        g = self.gains
        gamma, x3 = self._gamma, self.actuator_state
        t0 = self.model.sample_period
        beta = self.model.beta
        c = 0.5 * t0 if g.discretization == 'zoh' else 0.0
        f = self.model.coupling(x2)
        # Position coordinate of the law: X1 (euler) or z1 = X1 - T0/2 X2 (zoh).
        z = tuple(x1[j] - c * x2[j] for j in range(3))
        d1_hat, d2_hat = self.observer.estimate(z, x2)
        q = self._q
        if q:  # the Q-filter: what the law uses is the low-passed estimate
            f1, f2 = self.filtered_estimate
            d1_hat = tuple(q * f1[j] + (1.0 - q) * d1_hat[j] for j in range(3))
            d2_hat = tuple(q * f2[j] + (1.0 - q) * d2_hat[j] for j in range(3))
            self.filtered_estimate = (d1_hat, d2_hat)
        d1, d2 = (d1_hat, d2_hat) if g.use_observer else (ZERO3, ZERO3)
        e1s, e2s, v1s, chis, raw, out, sat = [], [], [], [], [], [], []
        for j in range(3):
            zd0 = ref[0][j] - c * rref[0][j]
            zd1 = ref[1][j] - c * rref[1][j]
            zd2 = ref[2][j] - c * rref[2][j]
            a, zeta = g.a1[j], g.zeta[j]
            e1 = z[j] - zd0                                       # e1(k)
            v1 = -(z[j] + d1[j] - zd1 + a * e1) / t0              # v1(k)
            zp = z[j] + t0 * x2[j] + d1[j]                        # predicted X1(k+1)
            chi = -(zp + d1[j] - zd2 + a * (zp - zd1)) / t0       # chi(k) = v1_hat(k+1)
            e2 = x2[j] - v1                                       # e2(k)
            u = -(t0 * f[j] + x2[j] + d2[j] - chi + zeta * e2) / (t0 * beta[j])  # U_j(k)
            if gamma:  # invert the actuator lag: the period average becomes u
                u = (u - gamma * x3[j]) / (1.0 - gamma)
            lim = g.command_limit[j]
            ua = min(max(u, -lim), lim) if lim > 0.0 else u
            e1s.append(e1)
            e2s.append(e2)
            v1s.append(v1)
            chis.append(chi)
            raw.append(u)
            out.append(ua)
            sat.append(ua != u)
        command = tuple(out)
        # eta_hat(k+1) from the input the applied command produces (after saturation).
        self.observer.advance(z, x2, self._actuate(command), f)
        self.status = ControllerStatus(
            tracking_error=tuple(x1[j] - ref[0][j] for j in range(3)),
            e1=tuple(e1s), e2=tuple(e2s), v1=tuple(v1s), chi=tuple(chis),
            d1_hat=d1_hat, d2_hat=d2_hat,
            d2_hat_command=tuple(d2_hat[j] / (t0 * beta[j]) for j in range(3)),
            command_raw=tuple(raw), command=command, saturated=tuple(sat))
        return command
