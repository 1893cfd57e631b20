r"""
Reference attitude trajectories (rad) and their rates (rad/s).

The paper's profile (Table 4) is :math:`\phi_d = 1.5\,\mathrm{erf}(0.3t)`,
:math:`\theta_d = 2.0\,\mathrm{erf}(0.3t)`, :math:`\psi_d = 0`.
"""

import math
from dataclasses import dataclass
from typing import Protocol

from ..core import defaults as D
from ..core.types import ZERO3, ReferencePreview
from ..core.validation import choice, finite, finite_vector, positive
from ..params.table import REFERENCE_TYPES


class Reference(Protocol):
    """A reference trajectory."""

    def sample(self, t: float) -> tuple:
        """Return ``(angles, rates)`` at time ``t`` (s), each a 3-tuple."""


def preview(reference: Reference, t: float, period: float) -> ReferencePreview:
    """Return the preview X1d(k), X1d(k+1), X1d(k+2) at ``t = k * period``."""
    s = [reference.sample(t + i * period) for i in range(3)]
    return ReferencePreview(tuple(a for a, _ in s), tuple(r for _, r in s))


@dataclass(frozen=True)
class ErfReference:
    r"""
    The paper's profile :math:`a_j\,\mathrm{erf}(c\,t)` per axis.

    Attributes
    ----------
    amplitude : tuple of float
        :math:`a_j` (rad); paper (1.5, 2.0, 0).
    rate : float
        :math:`c` (1/s); paper 0.3.

    """

    amplitude: tuple = D.REFERENCE_AMPLITUDE
    rate: float = D.REFERENCE_RATE

    def sample(self, t):
        """Return ``(angles, rates)`` at ``t``."""
        c = self.rate
        e = math.erf(c * t)
        de = 2.0 / math.sqrt(math.pi) * c * math.exp(-(c * t) ** 2)
        return (tuple(a * e for a in self.amplitude), tuple(a * de for a in self.amplitude))


@dataclass(frozen=True)
class StepReference:
    """Step from zero to ``amplitude`` at ``start`` (s)."""

    amplitude: tuple = (0.1, 0.1, 0.1)
    start: float = 0.0

    def sample(self, t):
        """Return ``(angles, rates)`` at ``t``."""
        return (self.amplitude if t >= self.start else ZERO3), ZERO3


@dataclass(frozen=True)
class SineReference:
    r""":math:`a_j \sin(2\pi f t)` per axis."""

    amplitude: tuple = (0.2, 0.2, 0.0)
    frequency: float = 0.5

    def sample(self, t):
        """Return ``(angles, rates)`` at ``t``."""
        w = 2.0 * math.pi * self.frequency
        s, c = math.sin(w * t), math.cos(w * t)
        return (tuple(a * s for a in self.amplitude), tuple(a * w * c for a in self.amplitude))


@dataclass(frozen=True)
class WaveReference:
    r"""
    Roll and pitch :math:`\tfrac{a_j}{2}(1 - \cos 2\pi f_j t)`, yaw :math:`a_3\,\mathrm{erf}(c t)`.

    The airframe scenario: smooth waves that start at rest and peak at
    :math:`a_1, a_2` (rad), and a yaw turn to :math:`a_3`.
    """

    amplitude: tuple = (0.2, 0.2, 0.5)
    frequencies: tuple = (0.5, 0.35)
    rate: float = D.REFERENCE_RATE

    def sample(self, t):
        """Return ``(angles, rates)`` at ``t``."""
        out, rates = [], []
        for a, f in zip(self.amplitude[:2], self.frequencies):
            w = 2.0 * math.pi * f
            out.append(0.5 * a * (1.0 - math.cos(w * t)))
            rates.append(0.5 * a * w * math.sin(w * t))
        c = self.rate
        out.append(self.amplitude[2] * math.erf(c * t))
        rates.append(self.amplitude[2] * 2.0 / math.sqrt(math.pi) * c * math.exp(-(c * t) ** 2))
        return tuple(out), tuple(rates)


@dataclass(frozen=True)
class HoldReference:
    """A constant attitude."""

    amplitude: tuple = ZERO3

    def sample(self, t):
        """Return ``(angles, zero rates)``."""
        return self.amplitude, ZERO3


def make_reference(kind='erf', amplitude=D.REFERENCE_AMPLITUDE, rate=D.REFERENCE_RATE,
                   frequency=0.5, start=0.0, frequencies=(0.5, 0.35)):
    """Build a reference by name (``erf``, ``step``, ``sine``, ``hold``), checking values."""
    choice('reference.type', kind, REFERENCE_TYPES)
    amplitude = finite_vector('reference.amplitude', amplitude)
    if kind == 'erf':
        return ErfReference(amplitude, positive('reference.rate', rate))
    if kind == 'step':
        return StepReference(amplitude, finite('reference.start', start))
    if kind == 'wave':
        return WaveReference(amplitude, finite_vector('reference.frequencies', frequencies, 2),
                             positive('reference.rate', rate))
    if kind == 'sine':
        return SineReference(amplitude, positive('reference.frequency', frequency))
    return HoldReference(amplitude)
