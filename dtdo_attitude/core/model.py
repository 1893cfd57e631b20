r"""
Quadrotor attitude model of the paper (Table 1, continuous and Euler forms).

State, per the paper: :math:`X_1 = (\phi, \theta, \psi)` (rad) and
:math:`X_2 = (\dot\phi, \dot\theta, \dot\psi)` (rad/s); the input
:math:`U = (U_1, U_2, U_3)` is in the paper's control units (N for the roll
and pitch thrust differences, N·m for the yaw moment).

.. math::

    \dot X_1 = X_2 + d_1, \qquad
    \dot X_2 = F(X_2) + \beta (U + \mu) + d_2,

    F(X_2) = (\alpha_1 x_4 x_6,\ \alpha_2 x_2 x_6,\ \alpha_3 x_2 x_4)

References
----------
Paper, "Mathematical Modeling of the Quadrotor Drone Dynamics": the
continuous model and the Euler discrete model
:math:`X_1(k+1) = T_0 X_2(k) + X_1(k) + D_1(k)`,
:math:`X_2(k+1) = T_0 F(k) + X_2(k) + T_0 \beta U(k) + D_2(k)`.

"""

import math
from dataclasses import dataclass, field, replace

import numpy as np

from . import defaults as D
from .airframe import Airframe
from .exceptions import ParameterError
from .parameters import checked
from .validation import positive


def coupling_terms(alpha, p, q, r):
    r"""
    Return :math:`F = (\alpha_1 q r,\ \alpha_2 p r,\ \alpha_3 p q)`, the one place it is written.

    ``p, q, r`` are the three rates :math:`x_2, x_4, x_6`: floats for one
    vehicle, or arrays of runs (any shape, broadcast), so the scalar law, the
    batched controllers and the vectorised plants share this line.
    """
    return (alpha[0] * q * r, alpha[1] * p * r, alpha[2] * p * q)


@dataclass(frozen=True)
class QuadModel:
    """
    Rigid-body constants of the attitude model (paper Table 1 defaults).

    Attributes
    ----------
    arm_length : float
        l, centre of mass to rotor (m).
    ixx, iyy, izz : float
        Body-frame principal moments of inertia (kg·m²).
    drag_coefficient : float
        K_d (N·m); maps PWM to yaw moment, not used by the attitude dynamics.
    sample_period : float
        T_0, the control sampling period (s).
    motor_time_constant : float
        First-order lag of the actuators (s), 0 for the paper's instant ones.
    input_delay : float
        Time from a tick to the instant its command starts to act (s): transport,
        the autopilot's mixer, the ESCs. The law runs on the state predicted for
        that instant; 0 is the paper's loop.
    rotors : Airframe or None
        The vehicle's rotors, where their constants are known: the controller then
        limits each command to what they deliver together
        (:class:`~dtdo_attitude.core.mixer.Mixer`) and records that as flown. None
        (the paper's vehicle) keeps the per-axis ``command_limit`` alone.

    """

    arm_length: float = D.ARM_LENGTH
    ixx: float = D.IXX
    iyy: float = D.IYY
    izz: float = D.IZZ
    drag_coefficient: float = D.DRAG_COEFFICIENT
    sample_period: float = D.SAMPLE_PERIOD
    motor_time_constant: float = D.MOTOR_TIME_CONSTANT
    input_delay: float = 0.0
    rotors: Airframe = None
    alpha: tuple = field(init=False, repr=False, compare=False)
    beta: tuple = field(init=False, repr=False, compare=False)
    alpha_array: np.ndarray = field(init=False, repr=False, compare=False)
    beta_array: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        for name in ('arm_length', 'ixx', 'iyy', 'izz', 'drag_coefficient', 'sample_period',
                     'motor_time_constant', 'input_delay'):  # the parameter table's ranges
            key = name if name == 'sample_period' else f'model.{name}'
            object.__setattr__(self, name, checked(key, getattr(self, name)))
        if self.rotors is not None and not isinstance(self.rotors, Airframe):
            raise ParameterError(f'model.rotors: expected an Airframe or None, '
                                 f'got {self.rotors!r}')
        ixx, iyy, izz = self.ixx, self.iyy, self.izz
        # alpha and beta, paper eq. after the continuous model.
        object.__setattr__(self, 'alpha', ((iyy - izz) / ixx, (izz - ixx) / iyy,
                                           (ixx - iyy) / izz))
        object.__setattr__(self, 'beta', (self.arm_length / ixx, self.arm_length / iyy,
                                          1.0 / izz))
        for name in ('alpha', 'beta'):
            arr = np.array(getattr(self, name))
            arr.setflags(write=False)
            object.__setattr__(self, f'{name}_array', arr)

    def coupling(self, x2):
        r"""
        Return :math:`F(X_2) = (\alpha_1 x_4 x_6, \alpha_2 x_2 x_6, \alpha_3 x_2 x_4)`.

        ``x2`` is a sequence of 3 rates (a tuple comes back) or an array whose last
        axis holds them (an array of that shape comes back).
        """
        if type(x2) is np.ndarray:
            return np.stack(coupling_terms(self.alpha, x2[..., 0], x2[..., 1], x2[..., 2]),
                            axis=-1)
        return coupling_terms(self.alpha, *x2)

    def actuator_lag(self, fraction=1.0):
        r"""
        Return :math:`(a, \gamma)` of ``fraction`` x the model's actuator lag, over one period.

        With the command U held over a period, the actuator state (the input
        the vehicle feels, control units) moves as :math:`x_3(k+1) = a x_3(k)
        + (1 - a) U(k)`, :math:`a = e^{-T_0/\tau_m}`, and its average over the
        period is :math:`(1 - \gamma) U(k) + \gamma x_3(k)` with
        :math:`\gamma = \tau_m (1 - a)/T_0`. Both are 0 for instant actuators.
        """
        tau = self.motor_time_constant * fraction
        if tau == 0.0:
            return 0.0, 0.0
        a = math.exp(-self.sample_period / tau)
        return a, tau * (1.0 - a) / self.sample_period

    def torque(self, u):
        """Return the body torque in N·m of a command in control units: l·U1, l·U2, U3."""
        return (self.arm_length * u[0], self.arm_length * u[1], float(u[2]))

    def command_from_torque(self, torque):
        """Inverse of :meth:`torque`."""
        return (torque[0] / self.arm_length, torque[1] / self.arm_length, float(torque[2]))

    def derivative(self, x1, x2, u, d1=(0.0, 0.0, 0.0), d2=(0.0, 0.0, 0.0)):
        r"""
        Continuous-time derivative :math:`(\dot X_1, \dot X_2)`.

        ``u`` is the effective input :math:`U + \mu` (control units); ``d1``
        (rad/s) and ``d2`` (rad/s²) are the paper's external disturbances.
        """
        f = self.coupling(x2)
        b = self.beta
        return (tuple(x2[j] + d1[j] for j in range(3)),
                tuple(f[j] + b[j] * u[j] + d2[j] for j in range(3)))

    def euler_step(self, x1, x2, u, big_d1=(0.0, 0.0, 0.0), big_d2=(0.0, 0.0, 0.0)):
        r"""
        One step of the paper's Euler model.

        .. math::

            X_1(k+1) = T_0 X_2 + X_1 + D_1, \quad
            X_2(k+1) = T_0 F + X_2 + T_0 \beta U + D_2

        ``big_d1``/``big_d2`` are the lumped discrete disturbances D1, D2.
        """
        t0 = self.sample_period
        f = self.coupling(x2)
        b = self.beta
        return (tuple(t0 * x2[j] + x1[j] + big_d1[j] for j in range(3)),
                tuple(t0 * f[j] + x2[j] + t0 * b[j] * u[j] + big_d2[j] for j in range(3)))

    def scaled(self, inertia_scale):
        """Return a copy whose three inertias are multiplied by ``inertia_scale``."""
        s = positive('inertia_scale', inertia_scale)
        return replace(self, ixx=self.ixx * s, iyy=self.iyy * s, izz=self.izz * s)
