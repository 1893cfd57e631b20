"""
The physical constants of a quadrotor airframe (a value object, SI units, body FLU).

Used by the rigid-body plant (:mod:`dtdo_attitude.sim.rigid_body`) and read
from ``config/airframes/<name>.yaml``; every constant is checked once, here,
with the field named.
"""

import math
from dataclasses import dataclass

import numpy as np

from .exceptions import ParameterError
from .validation import finite, positive

GRAVITY = 9.81  # m/s^2


@dataclass(frozen=True)
class Airframe:
    """
    Physical constants of a quadrotor (SI units, body FLU).

    Attributes
    ----------
    mass : float
        kg.
    inertia : tuple of 6 float
        Ixx, Iyy, Izz, Ixy, Ixz, Iyz (kg m²); J must be positive definite.
    arm_length : float
        Centre to rotor (m).
    geometry : str
        ``x`` (rotors at 45°) or ``+`` (rotors on the body axes).
    k_f : float
        Thrust coefficient, N/(rad/s)².
    k_m : float
        Drag-moment coefficient, N m/(rad/s)².
    w_min, w_max : float
        Rotor speed limits (rad/s), 0 <= w_min < w_max.
    motor_time_constant : float
        First-order rotor-speed lag (s); 0 = instant.
    directions : tuple of 4 int
        Spin direction of each rotor (+1 or -1), the sign of its drag moment about +z.

    """

    mass: float
    inertia: tuple
    arm_length: float
    geometry: str
    k_f: float
    k_m: float
    w_min: float
    w_max: float
    motor_time_constant: float
    directions: tuple = (1, -1, 1, -1)

    def __post_init__(self):
        positive('airframe.mass', self.mass)
        inertia = tuple(finite('model.inertia', v) for v in self.inertia)
        if len(inertia) != 6:
            raise ParameterError(f'model.inertia: expected 6 values (Ixx, Iyy, Izz, Ixy, Ixz, '
                                 f'Iyz), got {list(self.inertia)}')
        for name, v in zip(('model.ixx', 'model.iyy', 'model.izz'), inertia[:3]):
            positive(name, v)
        if np.any(np.linalg.eigvalsh(self.inertia_matrix) <= 0.0):
            raise ParameterError(f'model.inertia: the inertia matrix must be positive definite, '
                                 f'got {list(inertia)}')
        positive('model.arm_length', self.arm_length)
        if self.geometry not in ('x', '+'):
            raise ParameterError(f"airframe.geometry: expected one of x, +, got {self.geometry!r}")
        positive('rotor.k_f', self.k_f)
        positive('rotor.k_m', self.k_m)
        positive('rotor.w_min', self.w_min, allow_zero=True)
        positive('rotor.w_max', self.w_max)
        if not self.w_max > self.w_min:
            raise ParameterError(f'rotor.w_max: expected above rotor.w_min = {self.w_min!r}, '
                                 f'got {self.w_max!r}')
        positive('model.motor_time_constant', self.motor_time_constant, allow_zero=True)
        if len(self.directions) != 4 or any(d not in (1, -1) for d in self.directions) \
                or sum(self.directions) != 0:
            raise ParameterError(f'rotor.directions: expected 4 signs +1/-1 summing to 0, '
                                 f'got {list(self.directions)}')
        if self.hover_speed >= self.w_max:
            raise ParameterError(f'rotor.w_max: {self.w_max:g} rad/s cannot hold hover '
                                 f'({self.hover_speed:.1f} rad/s needed for {self.mass:g} kg)')

    @property
    def inertia_matrix(self):
        """Return J (3, 3)."""
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])

    @property
    def rotor_positions(self):
        """Return (4, 2): x, y of each rotor (m), FLU, in the order of ``directions``."""
        d = self.arm_length
        if self.geometry == '+':
            return np.array([[d, 0.0], [0.0, -d], [-d, 0.0], [0.0, d]])
        c = d / math.sqrt(2.0)
        return np.array([[c, c], [c, -c], [-c, -c], [-c, c]])

    @property
    def allocation(self):
        """Return A (4, 4): (collective thrust, moment x, y, z) = A f for rotor thrusts f."""
        xy = self.rotor_positions
        return np.vstack([np.ones(4), xy[:, 1], -xy[:, 0],
                          np.asarray(self.directions) * (self.k_m / self.k_f)])

    @property
    def hover_speed(self):
        """Rotor speed that holds hover (rad/s)."""
        return math.sqrt(self.mass * GRAVITY / (4.0 * self.k_f))

    def moment_limits(self):
        """
        Return the largest moment per axis (N m) available around hover, each axis alone.

        This is what ``command_limit`` derives from: the moment the mixer can
        add to the hover thrusts before a rotor reaches a limit.
        """
        f_hover = self.mass * GRAVITY / 4.0
        f_lo, f_hi = self.k_f * self.w_min ** 2, self.k_f * self.w_max ** 2
        room = min(f_hover - f_lo, f_hi - f_hover)
        inv = np.linalg.inv(self.allocation)
        out = []
        for axis in range(3):
            col = inv[:, axis + 1]  # thrust change per unit moment on this axis
            out.append(room / np.max(np.abs(col)))
        return tuple(float(v) for v in out)
