r"""
External disturbances :math:`d_1(t), d_2(t)`, broadcast over runs and times.

``d1`` is in rad/s (added to :math:`\dot X_1`), ``d2`` in rad/s² (added to
:math:`\dot X_2`). Both take times of shape (..., n) (or (m,)) and return an
array that broadcasts to ``t.shape + (3,)`` (a disturbance that is the same on
every axis returns ``t.shape + (1,)``, and one that is zero returns a scalar
zero array, so that 10 000 runs do not pay for it); parameters may be per run.

References
----------
Paper, Table 4: :math:`d_{1j} = d_{2j} = 0.002\sin(\pi t) + 0.002\sin(10\pi t)`.

"""

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..core import defaults as D
from ..core.validation import finite_vector


class Disturbance(Protocol):
    """External disturbance :math:`d_1(t), d_2(t)`."""

    def d1(self, t):
        """Return the rate disturbance at times ``t`` as ``t.shape + (3,)``, rad/s."""

    def d2(self, t):
        """Return the acceleration disturbance at times ``t``, rad/s²."""

    def both(self, t):
        """Return ``(d1(t), d2(t))`` (one evaluation where they share terms)."""


_ZERO = np.zeros(())


def _zeros(t):
    return _ZERO


@dataclass(frozen=True)
class NoDisturbance:
    """No external disturbance."""

    def d1(self, t):
        """Return zeros."""
        return _zeros(t)

    def d2(self, t):
        """Return zeros."""
        return _zeros(t)

    def both(self, t):
        """Return zeros twice."""
        z = _zeros(t)
        return z, z


@dataclass(frozen=True, eq=False)
class SinusoidalDisturbance:
    r"""
    Sum of two sines, the same on every axis (the paper's d1 and d2).

    .. math:: d(t) = a_1 \sin(\omega_1 t) + a_2 \sin(\omega_2 t)

    Attributes
    ----------
    amplitudes : array_like
        :math:`(a_1, a_2)`, (2,) or per run (n, 2); rad/s for d1, rad/s² for d2.
    omegas : tuple of float
        :math:`(\omega_1, \omega_2)` in rad/s (paper: :math:`\pi, 10\pi`).
    d1_enabled, d2_enabled : bool
        Switch each channel.

    """

    amplitudes: object = D.DISTURBANCE_AMPLITUDES
    omegas: tuple = D.DISTURBANCE_OMEGAS
    d1_enabled: bool = True
    d2_enabled: bool = True

    def __post_init__(self):
        amp = np.asarray(self.amplitudes, dtype=float)
        if amp.shape[-1:] != (2,) or not np.all(np.isfinite(amp)):
            finite_vector('disturbance.amplitudes', amp.reshape(-1), 2)
        object.__setattr__(self, 'amplitudes', amp)
        object.__setattr__(self, 'omegas', finite_vector('disturbance.omegas', self.omegas, 2))

    def _value(self, t):
        t = np.asarray(t, dtype=float)
        (w1, w2), a = self.omegas, self.amplitudes
        v = a[..., 0] * np.sin(w1 * t) + a[..., 1] * np.sin(w2 * t)
        return v[..., None]

    def scalar(self, t):
        """Return the sum of sines at float ``t`` for one run ((2,) amplitudes), as a float."""
        (w1, w2), (a1, a2) = self.omegas, self.amplitudes.tolist()
        return a1 * math.sin(w1 * t) + a2 * math.sin(w2 * t)

    def d1(self, t):
        """Return the rate disturbance at ``t``, rad/s."""
        return self._value(t) if self.d1_enabled else _zeros(t)

    def d2(self, t):
        """Return the acceleration disturbance at ``t``, rad/s²."""
        return self._value(t) if self.d2_enabled else _zeros(t)

    def both(self, t):
        """Return ``(d1, d2)`` from one evaluation of the sines."""
        v = self._value(t) if self.d1_enabled or self.d2_enabled else _zeros(t)
        z = v if self.d1_enabled and self.d2_enabled else _zeros(t)
        return (v if self.d1_enabled else z), (v if self.d2_enabled else z)


@dataclass(frozen=True, eq=False)
class StepTorqueDisturbance:
    r"""
    A constant torque from ``onset`` on, given in control units.

    Attributes
    ----------
    magnitude : array_like
        Equivalent additive input per axis (control units), (3,) or (n, 3).
    beta : array_like
        The true plant's :math:`\beta`, (3,) or (n, 3), turning it into rad/s².
    onset : array_like
        Start time (s), scalar or (n,).

    """

    magnitude: object
    beta: object
    onset: object = 0.0

    def __post_init__(self):
        object.__setattr__(self, 'magnitude', np.asarray(self.magnitude, dtype=float))
        object.__setattr__(self, 'beta', np.asarray(self.beta, dtype=float))
        object.__setattr__(self, 'onset', np.asarray(self.onset, dtype=float))

    def d1(self, t):
        """Return zeros."""
        return _zeros(t)

    def d2(self, t):
        """Return beta * magnitude after the onset."""
        on = (np.asarray(t, dtype=float) >= self.onset - 1e-12)[..., None]
        return on * (self.beta * self.magnitude)

    def both(self, t):
        """Return ``(zeros, d2)``."""
        return _zeros(t), self.d2(t)


@dataclass(frozen=True, eq=False)
class DisturbanceSum:
    """Sum of several disturbances."""

    parts: tuple

    def d1(self, t):
        """Return the summed rate disturbance."""
        return self.both(t)[0]

    def d2(self, t):
        """Return the summed acceleration disturbance."""
        return self.both(t)[1]

    def both(self, t):
        """Return the summed ``(d1, d2)``."""
        d1, d2 = _ZERO, _ZERO
        for part in self.parts:
            a, b = part.both(t)
            d1 = d1 + a if a is not _ZERO else d1
            d2 = d2 + b if b is not _ZERO else d2
        return d1, d2
