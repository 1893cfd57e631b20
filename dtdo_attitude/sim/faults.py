r"""
Actuator faults, broadcast over runs and times (swappable parts).

A fault maps the commanded input U to the input the actuators produce. Every
parameter may be a scalar, one value per axis (3,), one per run (n,) or one
per run and axis (n, 3); :meth:`Fault.effective` takes the command of shape
(..., n, 3) (or (3,)) and the times of shape (..., n) (or (m,)) and returns
the produced input broadcast to (..., n, 3). One object therefore serves one
vehicle (``dtdo sim``, ``quad_plant_sim``) and 10 000 Monte Carlo runs.

References
----------
Paper, Table 4: additive fault :math:`\mu(k+1) = \mu(k) + T_0(-\mu(k) + \Delta\mu)`
from t = 10 s with :math:`\Delta\mu = (5, 5, 5)`.

"""

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..core import defaults as D
from ..core.exceptions import ParameterError

_EPS = 1e-12  # onset tolerance (s): a sample stamped at the onset is faulty


class Fault(Protocol):
    """An actuator fault: maps the commanded input to the produced one."""

    def effective(self, u, t):
        """Return the produced input (..., n, 3) for command ``u`` at times ``t``."""


def _per_run(value):
    """Array broadcastable against times (..., n): a scalar or (n,)."""
    return np.asarray(value, dtype=float)


def _per_axis(value):
    """Array broadcastable against (..., n, 3): scalar, (3,) or (n, 3)."""
    return np.asarray(value, dtype=float)


def _on(t, onset):
    """Return (..., n, 1) booleans: the fault is active at ``t``."""
    return (np.asarray(t, dtype=float) >= _per_run(onset) - _EPS)[..., None]


def _check(name, array, low=-np.inf, high=np.inf, never=False):
    """Return ``array`` if every value is finite (or +inf with ``never``) and in range."""
    bad = np.isnan(array) | (np.isinf(array) & ~(never & np.isposinf(array)))
    if np.any(bad) or np.any((array < low) | (array > high)):
        span = 'finite values' if np.isinf(low) and np.isinf(high) else \
            f'values in [{low:g}, {high:g}]'
        raise ParameterError(f'{name}: expected {span}, got {np.asarray(array).tolist()}')
    return array


@dataclass(frozen=True)
class NoFault:
    """Healthy actuators."""

    def effective(self, u, t):
        """Return ``u`` broadcast over the times."""
        shape = np.shape(t) + (3,)
        return np.broadcast_to(np.asarray(u, dtype=float), shape)


@dataclass(frozen=True, eq=False)
class AdditiveFault:
    r"""
    The paper's additive first-order fault :math:`U + \mu`.

    Continuous form :math:`\mu = \Delta\mu(1 - e^{-(t - t_0)/\tau})` from the
    onset; with ``period`` set, the paper's Euler recursion
    :math:`\mu(k+1) = \mu(k) + (T_0/\tau)(-\mu(k) + \Delta\mu)`, whose closed
    form is :math:`\Delta\mu(1 - (1 - T_0/\tau)^{k - k_0})`. A time constant
    of 0 is a step. An onset of ``inf`` never happens (a run without this fault).

    Attributes
    ----------
    magnitude : array_like
        :math:`\Delta\mu`, (3,) or (n, 3) (control units).
    onset : array_like
        :math:`t_0` (s), scalar or (n,).
    time_constant : array_like
        :math:`\tau` (s), scalar or (n,); the paper's recursion has 1 s.
    period : float or None
        :math:`T_0` for the paper's discrete recursion, None for continuous.

    """

    magnitude: object = D.FAULT_MAGNITUDE
    onset: object = D.FAULT_ONSET
    time_constant: object = D.FAULT_TIME_CONSTANT
    period: float = None

    def __post_init__(self):
        object.__setattr__(self, 'magnitude', _check('fault.magnitude',
                                                     _per_axis(self.magnitude)))
        object.__setattr__(self, 'onset', _check('fault.onset_time', _per_run(self.onset),
                                                 never=True))
        object.__setattr__(self, 'time_constant', _check(
            'fault.time_constant', _per_run(self.time_constant), 0.0))

    def bias(self, t):
        r"""Return :math:`\mu(t)`, shape ``t.shape + (3,)``."""
        t = np.asarray(t, dtype=float)
        on = t >= self.onset - _EPS
        if not on.any():  # before the onset (every run): the cheap answer
            return np.zeros(t.shape + (3,))
        s = np.maximum(t - self.onset, 0.0)
        tau = self.time_constant
        if tau.ndim == 0:  # one time constant for every run (one vehicle): fewer array ops
            if tau <= 0.0:
                shape = on * 1.0
            elif self.period is None:
                shape = on * -np.expm1(-s / float(tau))
            else:
                shape = on * (1.0 - (1.0 - self.period / float(tau))
                              ** np.floor(s / self.period + 1e-9))
            return shape[..., None] * self.magnitude
        step = tau <= 0.0
        safe = np.where(step, 1.0, tau)
        if self.period is None:
            shape = -np.expm1(-s / safe)
        else:
            shape = 1.0 - (1.0 - self.period / safe) ** np.floor(s / self.period + 1e-9)
        shape = np.where(step, 1.0, shape)
        return np.where(on, shape, 0.0)[..., None] * self.magnitude

    def effective(self, u, t):
        r"""Return :math:`U + \mu(t)`."""
        return np.asarray(u, dtype=float) + self.bias(t)


@dataclass(frozen=True, eq=False)
class LossOfEffectiveness:
    """
    Multiplicative fault: each axis produces ``(1 - loss) U`` after the onset.

    Attributes
    ----------
    loss : array_like
        Lost fraction in [0, 1], (3,) or (n, 3) (0.5 = half the authority).
    onset : array_like
        Start time (s), scalar or (n,).

    """

    loss: object = (0.5, 0.0, 0.0)
    onset: object = D.FAULT_ONSET

    def __post_init__(self):
        object.__setattr__(self, 'loss', _check('fault.magnitude (loss fraction)',
                                                _per_axis(self.loss), 0.0, 1.0))
        object.__setattr__(self, 'onset', _check('fault.onset_time', _per_run(self.onset),
                                                 never=True))

    def effective(self, u, t):
        """Return the scaled input."""
        return np.where(_on(t, self.onset), 1.0 - self.loss, 1.0) * np.asarray(u, dtype=float)


@dataclass(frozen=True, eq=False)
class StuckActuator:
    """
    Axes whose actuator stops responding and holds ``value`` after the onset.

    Attributes
    ----------
    value : array_like
        Input a stuck axis keeps producing (control units), (3,) or (n, 3).
    axes : array_like of bool
        Which axes are stuck, (3,) or (n, 3).
    onset : array_like
        Start time (s), scalar or (n,).

    """

    value: object = (0.0, 0.0, 0.0)
    axes: object = (True, False, False)
    onset: object = D.FAULT_ONSET

    def __post_init__(self):
        object.__setattr__(self, 'value', _check('fault.magnitude (stuck value)',
                                                 _per_axis(self.value)))
        object.__setattr__(self, 'axes', np.asarray(self.axes, dtype=bool))
        object.__setattr__(self, 'onset', _check('fault.onset_time', _per_run(self.onset),
                                                 never=True))

    def effective(self, u, t):
        """Return ``u`` with the stuck axes replaced after the onset."""
        return np.where(_on(t, self.onset) & self.axes, self.value, np.asarray(u, dtype=float))


@dataclass(frozen=True, eq=False)
class FaultChain:
    """Several faults applied in order (e.g. a batch whose runs have different fault types)."""

    faults: tuple

    def effective(self, u, t):
        """Apply each fault to the output of the previous one."""
        for fault in self.faults:
            u = fault.effective(u, t)
        return u

    @property
    def onset(self):
        """Earliest onset per run over the chain (inf for none)."""
        onsets = [np.asarray(f.onset, dtype=float) for f in self.faults if hasattr(f, 'onset')]
        return np.minimum.reduce(onsets) if onsets else np.inf
