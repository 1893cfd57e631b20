"""
Value objects shared by the core: states, reference previews, commands.

Frames and units: angles are the model's Euler angles (roll, pitch, yaw; rad);
rates are the model's :math:`X_2` (rad/s), which the paper's attitude model
identifies with the body rates; commands are in the paper's control units
(see :class:`dtdo_attitude.model.QuadModel`).
"""

from dataclasses import dataclass

from .exceptions import StateError
from .validation import finite_vector

ZERO3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class AttitudeState:
    r"""
    Attitude state of one sample.

    Attributes
    ----------
    attitude : tuple of float
        :math:`X_1 = (\phi, \theta, \psi)` (rad).
    rates : tuple of float
        :math:`X_2 = (\dot\phi, \dot\theta, \dot\psi)` (rad/s).

    """

    attitude: tuple = ZERO3
    rates: tuple = ZERO3

    @classmethod
    def checked(cls, attitude, rates):
        """Build a state after checking both vectors are 3 finite floats."""
        return cls(finite_vector('attitude', attitude), finite_vector('rates', rates))


@dataclass(frozen=True)
class ReferencePreview:
    r"""
    Reference at samples k, k+1 and k+2, as the discrete law needs it.

    Attributes
    ----------
    angles : tuple of three 3-tuples
        :math:`X_{1d}(k), X_{1d}(k+1), X_{1d}(k+2)` (rad).
    rates : tuple of three 3-tuples
        :math:`\dot X_{1d}` at the same samples (rad/s); used by the ``zoh``
        discretization only.

    """

    angles: tuple
    rates: tuple = (ZERO3, ZERO3, ZERO3)

    @classmethod
    def checked(cls, angles, rates=None):
        """Build a preview after checking shapes and finiteness."""
        rates = (ZERO3, ZERO3, ZERO3) if rates is None else rates
        if len(angles) != 3 or len(rates) != 3:
            raise StateError(f'reference preview: expected 3 samples (k, k+1, k+2), '
                             f'got {len(angles)} angles and {len(rates)} rates')
        return cls(tuple(finite_vector(f'reference angles[k+{i}]', a)
                         for i, a in enumerate(angles)),
                   tuple(finite_vector(f'reference rates[k+{i}]', r)
                         for i, r in enumerate(rates)))

    @classmethod
    def hold(cls, angles):
        """Preview of a constant reference."""
        a = finite_vector('reference angles', angles)
        return cls((a, a, a))
