r"""
External disturbances, actuator faults and sensor noise (swappable parts).

Each family is a small :class:`typing.Protocol`; the plants evaluate them on an
array of times so that one call serves a whole control period.

Units: ``d1`` in rad/s (added to :math:`\dot X_1`), ``d2`` in rad/s² (added
to :math:`\dot X_2`), fault outputs in control units (the input the
actuators actually produce).

References
----------
Paper, Table 4: :math:`d_{1j} = d_{2j} = 0.002\sin(\pi t) + 0.002\sin(10\pi t)`,
additive fault :math:`\mu(k+1) = \mu(k) + T_0(-\mu(k) + \Delta\mu)` from
t = 10 s with :math:`\Delta\mu = (5, 5, 5)`.

"""

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .types import ZERO3
from .validation import finite, finite_vector, positive, vector_in


class Disturbance(Protocol):
    """External disturbance :math:`d_1(t), d_2(t)`."""

    def d1(self, t: np.ndarray) -> np.ndarray:
        """Return the rate disturbance at times ``t`` (shape (n,)) as (n, 3), rad/s."""

    def d2(self, t: np.ndarray) -> np.ndarray:
        """Return the acceleration disturbance at times ``t`` as (n, 3), rad/s²."""


class Fault(Protocol):
    """An actuator fault: maps the commanded input to the produced one."""

    def effective(self, u: tuple, t: np.ndarray) -> np.ndarray:
        """Return the produced input (n, 3) for command ``u`` held over times ``t``."""


@dataclass(frozen=True)
class NoDisturbance:
    """No external disturbance."""

    def d1(self, t):
        """Return zeros."""
        return np.zeros((np.size(t), 3))

    def d2(self, t):
        """Return zeros."""
        return np.zeros((np.size(t), 3))


@dataclass(frozen=True)
class SinusoidalDisturbance:
    r"""
    Sum of two sines, the same on every axis (the paper's d1 and d2).

    .. math:: d(t) = a_1 \sin(\omega_1 t) + a_2 \sin(\omega_2 t)

    Attributes
    ----------
    amplitudes : tuple of float
        :math:`(a_1, a_2)` in rad/s for d1 and rad/s² for d2.
    omegas : tuple of float
        :math:`(\omega_1, \omega_2)` in rad/s (paper: :math:`\pi, 10\pi`).
    d1_enabled, d2_enabled : bool
        Switch each channel.

    """

    amplitudes: tuple = (0.002, 0.002)
    omegas: tuple = (math.pi, 10.0 * math.pi)
    d1_enabled: bool = True
    d2_enabled: bool = True

    def __post_init__(self):
        object.__setattr__(self, 'amplitudes',
                           finite_vector('disturbance.amplitudes', self.amplitudes, 2))
        object.__setattr__(self, 'omegas', finite_vector('disturbance.omegas', self.omegas, 2))

    def _value(self, t):
        t = np.asarray(t, dtype=float)
        (a1, a2), (w1, w2) = self.amplitudes, self.omegas
        v = a1 * np.sin(w1 * t) + a2 * np.sin(w2 * t)
        return np.repeat(v.reshape(-1, 1), 3, axis=1)

    def d1(self, t):
        """Return the rate disturbance at ``t``, rad/s."""
        return self._value(t) if self.d1_enabled else np.zeros((np.size(t), 3))

    def d2(self, t):
        """Return the acceleration disturbance at ``t``, rad/s²."""
        return self._value(t) if self.d2_enabled else np.zeros((np.size(t), 3))


@dataclass(frozen=True)
class StepTorqueDisturbance:
    r"""
    A constant torque disturbance from ``onset`` on, given in control units.

    Attributes
    ----------
    magnitude : tuple of float
        Equivalent additive input per axis (control units).
    beta : tuple of float
        The plant's :math:`\beta`, to turn it into rad/s².
    onset : float
        Start time (s).

    """

    magnitude: tuple
    beta: tuple
    onset: float = 0.0

    def d1(self, t):
        """Return zeros."""
        return np.zeros((np.size(t), 3))

    def d2(self, t):
        """Return beta * magnitude after the onset."""
        on = (np.asarray(t, dtype=float).reshape(-1, 1) >= self.onset)
        return on * (np.asarray(self.beta) * np.asarray(self.magnitude))


@dataclass(frozen=True)
class NoFault:
    """Healthy actuators."""

    def effective(self, u, t):
        """Return ``u`` unchanged on every time."""
        return np.broadcast_to(np.asarray(u, dtype=float), (np.size(t), 3))


@dataclass(frozen=True)
class AdditiveFault:
    r"""
    The paper's additive first-order fault :math:`U + \mu`.

    Continuous form :math:`\dot\mu = (\Delta\mu - \mu)/\tau` from ``onset``,
    i.e. :math:`\mu = \Delta\mu(1 - e^{-(t - t_0)/\tau})`; with ``period`` set
    it is the paper's Euler recursion
    :math:`\mu(k+1) = \mu(k) + (T_0/\tau)(-\mu(k) + \Delta\mu)`, whose closed
    form is :math:`\Delta\mu(1 - (1 - T_0/\tau)^{k - k_0})`. ``time_constant``
    0 is a step.

    Attributes
    ----------
    magnitude : tuple of float
        :math:`\Delta\mu` per axis (control units).
    onset : float
        :math:`t_0` (s).
    time_constant : float
        :math:`\tau` (s); the paper's recursion has :math:`\tau = 1` s.
    period : float or None
        :math:`T_0` to use the paper's discrete recursion, None for continuous.

    """

    magnitude: tuple = (5.0, 5.0, 5.0)
    onset: float = 10.0
    time_constant: float = 1.0
    period: float = None

    def __post_init__(self):
        object.__setattr__(self, 'magnitude', finite_vector('fault.magnitude', self.magnitude))
        object.__setattr__(self, 'onset', finite('fault.onset_time', self.onset))
        object.__setattr__(self, 'time_constant',
                           positive('fault.time_constant', self.time_constant, allow_zero=True))

    def bias(self, t):
        r"""Return :math:`\mu(t)` as an (n, 3) array."""
        t = np.asarray(t, dtype=float).reshape(-1)
        s = t - self.onset
        on = s >= -1e-12
        tau = self.time_constant
        if tau == 0.0:
            shape = on.astype(float)
        elif self.period is None:
            shape = np.where(on, -np.expm1(-np.maximum(s, 0.0) / tau), 0.0)
        else:
            steps = np.floor(np.maximum(s, 0.0) / self.period + 1e-9)
            shape = np.where(on, 1.0 - (1.0 - self.period / tau) ** steps, 0.0)
        return shape.reshape(-1, 1) * np.asarray(self.magnitude)

    def effective(self, u, t):
        r"""Return :math:`U + \mu(t)`."""
        return np.asarray(u, dtype=float) + self.bias(t)


@dataclass(frozen=True)
class LossOfEffectiveness:
    """
    Multiplicative fault: each axis produces ``(1 - loss) * U`` after onset.

    Attributes
    ----------
    loss : tuple of float
        Lost fraction per axis in [0, 1] (0.5 = half the authority).
    onset : float
        Start time (s).

    """

    loss: tuple = (0.5, 0.0, 0.0)
    onset: float = 10.0

    def __post_init__(self):
        object.__setattr__(self, 'loss', vector_in('fault.magnitude (loss fraction)', self.loss,
                                                   0.0, 1.0, closed=True))
        object.__setattr__(self, 'onset', finite('fault.onset_time', self.onset))

    def effective(self, u, t):
        """Return the scaled input."""
        on = np.asarray(t, dtype=float).reshape(-1, 1) >= self.onset - 1e-12
        gain = np.where(on, 1.0 - np.asarray(self.loss), 1.0)
        return gain * np.asarray(u, dtype=float)


@dataclass(frozen=True)
class StuckActuator:
    """
    Axes whose actuator stops responding and holds ``value`` after onset.

    Attributes
    ----------
    value : tuple of float
        Input the stuck axis keeps producing (control units).
    axes : tuple of bool
        Which axes are stuck.
    onset : float
        Start time (s).

    """

    value: tuple = ZERO3
    axes: tuple = (True, False, False)
    onset: float = 10.0

    def __post_init__(self):
        object.__setattr__(self, 'value', finite_vector('fault.magnitude (stuck value)',
                                                        self.value))
        object.__setattr__(self, 'axes', tuple(bool(a) for a in self.axes))
        object.__setattr__(self, 'onset', finite('fault.onset_time', self.onset))

    def effective(self, u, t):
        """Return ``u`` with the stuck axes replaced after the onset."""
        on = np.asarray(t, dtype=float).reshape(-1, 1) >= self.onset - 1e-12
        mask = on & np.asarray(self.axes).reshape(1, 3)
        return np.where(mask, np.asarray(self.value), np.asarray(u, dtype=float))


@dataclass
class SensorNoise:
    """
    White Gaussian measurement noise, drawn from a generator the caller seeds.

    Attributes
    ----------
    angle_std : float
        Standard deviation on the attitude (rad).
    rate_std : float
        Standard deviation on the rates (rad/s).
    rng : numpy.random.Generator
        Source of randomness (pass ``np.random.default_rng(seed)``).

    """

    angle_std: float = 0.0
    rate_std: float = 0.0
    rng: np.random.Generator = None

    def __post_init__(self):
        self.angle_std = positive('noise.angle_std', self.angle_std, allow_zero=True)
        self.rate_std = positive('noise.rate_std', self.rate_std, allow_zero=True)
        if self.rng is None:
            self.rng = np.random.default_rng(0)

    @property
    def active(self):
        """Tell whether any standard deviation is positive."""
        return self.angle_std > 0.0 or self.rate_std > 0.0

    def sample(self):
        """Return (attitude noise, rate noise), each a 3-tuple."""
        if not self.active:
            return ZERO3, ZERO3
        n = self.rng.standard_normal(6)
        return (tuple((self.angle_std * n[:3]).tolist()),
                tuple((self.rate_std * n[3:]).tolist()))
