r"""
Recovery from a tumble: a quaternion attitude loop over a body-rate damper.

The paper's law works in Euler angles and assumes a vehicle near its
reference. After an Imu outage with a fault acting (the controller is blind,
so it commands zero torque), the vehicle can come back spinning at tens of
rad/s, upside down, near pitch :math:`\pm\pi/2`. There the Euler law pushes
energy in instead of taking it out: in the soak it kept a Crazyflie-like
vehicle tumbling at 60 rad/s. This module flies such a vehicle back the way
PX4's attitude and rate controllers do, with no Euler angles:

.. math::

    q_e = q_r^{-1} \otimes q, \qquad
    \omega_{sp} = \operatorname{sat}_{\omega_{max}}\big(-2 k_q \operatorname{sign}(w_e)\,
                  \vec q_e\big)

    M = \operatorname{sat}\big(J k_\omega (\omega_{sp} - \omega) + I
        + \omega \times J\omega\big), \qquad
    I(k+1) = \operatorname{sat}_{I_{max}}\big(I(k) + T_0 J k_i (\omega_{sp} - \omega)\big)

(body frame, FLU; :math:`q_r` the reference attitude, :math:`w_e` the
scalar part of :math:`q_e`, so the error is taken the short way round). The
rate gain comes from the actuator: a proportional rate loop over a first-
order lag :math:`\tau_m` has damping :math:`1/(2\sqrt{k_\omega \tau_m})`, so
:math:`k_\omega = 0.8/\tau_m` gives 0.56, capped at :math:`0.25/T_0` (pole
0.75 for instant actuators); over tumbles after Imu gaps of 0.03-1.5 s, 0.8
recovered the Crazyflie (72 ms motors) in 1.5 s (median) against 2.4 s with
0.51 (damping 0.7) and 2.2 s with 1.2; :math:`k_q = k_\omega / 4` keeps the attitude
loop a quarter as fast. The integrator is PX4's rate integrator: zero at
:math:`k_i = k_\omega^2 / 4`, limited per axis to ``integrator_fraction`` of
the command limit and frozen on an axis whose command saturates. Without it
a fault of a few percent of the authority balances the damping at a steady
spin: 5.6 rad/s on the Crazyflie with ``k_\omega`` = 7.1/s under a 7% roll
fault. When recovery hands back, the DTDO starts afresh and takes the fault.

:class:`RecoverySupervisor` engages it when the attitude error or the body
rate is large (after an outage, or whenever the vehicle is far from its
reference) and hands back to the DTDO with hysteresis.

References
----------
PX4 ``AttitudeControl`` (quaternion error, :math:`\omega_{sp} = 2 k\,
\operatorname{sign}(w_e) \vec q_e`) and ``RateControl`` (rate P with the
gyroscopic feed-forward), ``src/modules/mc_att_control``.

"""

import math
from dataclasses import dataclass, field

from .exceptions import ParameterError
from .model import QuadModel
from .types import ZERO3
from .parameters import checked

# k_w tau_m of the rate loop over a first-order actuator: damping 1 / (2 sqrt(k_w tau_m)) = 0.56.
LAG_PRODUCT = 0.8


def quaternion_error(q, q_ref):
    """
    Return the error quaternion ``q_ref^-1 * q`` (x, y, z, w), scalar part made >= 0.

    Both are (x, y, z, w) unit quaternions; the result rotates the reference
    frame into the vehicle's, the short way round.
    """
    x2, y2, z2, w2 = q
    x1, y1, z1, w1 = -q_ref[0], -q_ref[1], -q_ref[2], q_ref[3]
    e = (w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
         w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
         w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
         w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2)
    return e if e[3] >= 0.0 else tuple(-v for v in e)


def error_angle(q, q_ref):
    """Return the angle (rad, in [0, pi]) of the rotation from ``q_ref`` to ``q``."""
    w = abs(sum(a * b for a, b in zip(q, q_ref)))
    return 2.0 * math.acos(min(1.0, w))


@dataclass(frozen=True)
class RecoveryGains:
    r"""
    Gains and thresholds of the recovery mode.

    Attributes
    ----------
    enter_angle : float
        Attitude error (rad) above which recovery engages.
    enter_rate : float
        Body-rate norm (rad/s) above which recovery engages.
    exit_angle : float
        Recovery hands back once the error is below this (rad) ...
    exit_rate : float
        ... and the body-rate norm below this (rad/s).
    max_rate : float
        Largest rate set point (rad/s) the attitude loop asks for.
    rate_gain : float
        :math:`k_\omega` (1/s); 0 derives it from the model's motor time
        constant (see the module docstring).
    integrator_fraction : float
        Per-axis limit of the rate integrator, a fraction of the command limit
        (PX4's ``MC_*RATE_LIM``-style integrator limit; 0.3 is its default).

    """

    enter_angle: float = 1.0
    enter_rate: float = 10.0
    exit_angle: float = 0.2
    exit_rate: float = 1.0
    max_rate: float = 5.0
    rate_gain: float = 0.0
    integrator_fraction: float = 0.3

    @classmethod
    def from_values(cls, values):
        """Build from ``{'recovery.enter_angle': ..., ...}`` (the node's parameter names)."""
        names = ('enter_angle', 'enter_rate', 'exit_angle', 'exit_rate', 'max_rate',
                 'rate_gain', 'integrator_fraction')
        return cls(**{n: float(values[f'recovery.{n}']) for n in names})

    def __post_init__(self):
        for name in ('enter_angle', 'enter_rate', 'exit_angle', 'exit_rate', 'max_rate',
                     'rate_gain', 'integrator_fraction'):  # the parameter table's ranges
            object.__setattr__(self, name, checked(f'recovery.{name}', getattr(self, name)))
        if not self.exit_angle < self.enter_angle:
            raise ParameterError(f'recovery.exit_angle: expected below recovery.enter_angle '
                                 f'{self.enter_angle!r}, got {self.exit_angle!r}')
        if not self.exit_rate < self.enter_rate:
            raise ParameterError(f'recovery.exit_rate: expected below recovery.enter_rate '
                                 f'{self.enter_rate!r}, got {self.exit_rate!r}')


@dataclass(frozen=True)
class RecoveryStatus:
    r"""
    What the recovery mode did on its last tick (for logging).

    Attributes
    ----------
    engaged : bool
        True while recovery flies the vehicle.
    error_angle : float
        Attitude error from the reference (rad).
    rate_norm : float
        Body-rate norm (rad/s).
    rate_setpoint : tuple of float
        :math:`\omega_{sp}` (rad/s, body).
    command : tuple of float
        The command it returned (control units).

    """

    engaged: bool = False
    error_angle: float = 0.0
    rate_norm: float = 0.0
    rate_setpoint: tuple = ZERO3
    command: tuple = ZERO3


@dataclass
class RecoveryController:
    """
    Quaternion attitude P over a body-rate P with gyroscopic feed-forward.

    Parameters
    ----------
    model : QuadModel
        Gives the inertia (diagonal), the arm length (torque -> control units),
        the sample period and the motor time constant.
    command_limit : tuple of float
        Per-axis |U| limit (control units); 0 = none.
    gains : RecoveryGains

    """

    model: QuadModel = field(default_factory=QuadModel)
    command_limit: tuple = ZERO3
    gains: RecoveryGains = field(default_factory=RecoveryGains)

    def __post_init__(self):
        m = self.model
        k = self.gains.rate_gain
        if not k:
            cap = 0.25 / m.sample_period
            k = min(cap, LAG_PRODUCT / m.motor_time_constant) if m.motor_time_constant > 0 else cap
        self.rate_gain = k
        self.attitude_gain = 0.25 * k
        self.integral_gain = 0.25 * k * k
        self.inertia = (m.ixx, m.iyy, m.izz)
        limits = m.torque(tuple(self.command_limit))
        self._i_max = tuple(self.gains.integrator_fraction * abs(v) if v else math.inf
                            for v in limits)
        self.reset()

    def reset(self):
        """Empty the rate integrator."""
        self.integral = ZERO3
        self.last = (ZERO3, ZERO3)

    def update(self, quaternion, body_rates, reference):
        """
        Return the command U (control units) toward ``reference`` (x, y, z, w).

        ``quaternion`` is the vehicle's attitude (x, y, z, w), ``body_rates``
        its body angular velocity (rad/s); both already checked by the gate.
        """
        e = quaternion_error(quaternion, reference)
        kq, kw, cap = self.attitude_gain, self.rate_gain, self.gains.max_rate
        sp = [-2.0 * kq * e[j] for j in range(3)]
        norm = math.sqrt(sum(v * v for v in sp))
        if norm > cap:
            sp = [v * cap / norm for v in sp]
        w = body_rates
        jx, jy, jz = self.inertia
        jw = (jx * w[0], jy * w[1], jz * w[2])
        gyro = (w[1] * jw[2] - w[2] * jw[1], w[2] * jw[0] - w[0] * jw[2],
                w[0] * jw[1] - w[1] * jw[0])
        ew = [sp[j] - w[j] for j in range(3)]
        integ = self.integral
        moment = tuple(self.inertia[j] * kw * ew[j] + integ[j] + gyro[j] for j in range(3))
        u = self.model.command_from_torque(moment)
        out = tuple(min(max(u[j], -lim), lim) if lim > 0.0 else u[j]
                    for j, lim in enumerate(self.command_limit))
        t0, ki = self.model.sample_period, self.integral_gain
        new = []
        for j in range(3):
            step = t0 * self.inertia[j] * ki * ew[j]
            if out[j] != u[j] and step * u[j] > 0.0:
                step = 0.0  # anti-windup: do not integrate into the limit
            cap = self._i_max[j]
            new.append(min(max(integ[j] + step, -cap), cap))
        self.integral = tuple(new)
        self.last = (tuple(sp), out)
        return out


@dataclass
class RecoverySupervisor:
    """
    Decide, each flying tick, whether recovery or the DTDO flies.

    ``step(quaternion, body_rates, reference)`` returns the recovery command,
    or None when the DTDO should fly; ``handed_back`` is True on the tick
    recovery ends, when the DTDO must start with a fresh observer and the
    Euler angles taken nearest the reference.
    """

    controller: RecoveryController
    engaged: bool = False
    engagements: int = 0
    ticks: int = 0
    handed_back: bool = False
    status: RecoveryStatus = field(default_factory=RecoveryStatus)

    def step(self, quaternion, body_rates, reference):
        """Return the recovery command, or None if the DTDO flies this tick."""
        g = self.controller.gains
        angle = error_angle(quaternion, reference)
        rate = math.sqrt(sum(v * v for v in body_rates))
        self.handed_back = False
        if not self.engaged and (angle > g.enter_angle or rate > g.enter_rate):
            self.engaged = True
            self.engagements += 1
            self.controller.reset()
        elif self.engaged and angle < g.exit_angle and rate < g.exit_rate:
            self.engaged = False
            self.handed_back = True
        if not self.engaged:
            self.status = RecoveryStatus(False, angle, rate)
            return None
        self.ticks += 1
        u = self.controller.update(quaternion, body_rates, reference)
        self.status = RecoveryStatus(True, angle, rate, self.controller.last[0], u)
        return u

    def reset(self):
        """Forget whether recovery was engaged (counters are kept); empty its integrator."""
        self.controller.reset()
        self.engaged = False
        self.handed_back = False
        self.status = RecoveryStatus()
