r"""
The rigid-body multirotor: quaternion attitude, body rates, lagging rotors, a mixer with limits.

State per run: the attitude quaternion :math:`q` (x, y, z, w; world ENU ->
body FLU), the body angular velocity :math:`\omega` (rad/s, FLU) and the speed
:math:`\Omega_i` of each rotor (rad/s).

.. math::

    \dot q = \tfrac12\, q \otimes (0, \omega + d_1), \qquad
    J\dot\omega = \tau(\Omega) + J d_2 - \omega \times J\omega, \qquad
    \dot\Omega_i = (\Omega_{c,i} - \Omega_i)/\tau_m

with thrust :math:`f_i = k_f \Omega_i^2` along body z and drag moment
:math:`s_i k_m \Omega_i^2` about it, so :math:`\tau = (\sum y_i f_i,
-\sum x_i f_i, \sum s_i k_m \Omega_i^2)` for rotor i at :math:`(x_i, y_i)`
spinning in direction :math:`s_i`. Position is not simulated: attitude is the
point. A collective thrust :math:`m g / (\cos\phi\cos\theta)` holds hover, so a
moment command costs what the mixer makes it cost.

Each period the commanded moment (the controller's U in control units, made
a moment by :meth:`QuadModel.torque <dtdo_attitude.core.model.QuadModel.torque>`,
after the actuator fault the scenario names) is allocated to rotor thrusts.
When a rotor would leave :math:`[f_{min}, f_{max}]`, the collective thrust is
lowered to make room for roll and pitch (scaled down together only if a rotor's
whole range is too small), and yaw takes what room is left: PX4's order with
air-mode off. The saturation is counted per run. Rotor faults
act on the rotors: a lost fraction of thrust and drag moment, or a rotor stuck
at a speed.

The plant reports ``attitude`` (ZYX Euler angles, continuous) and ``rates``
(their time derivatives) like the paper's plants, plus ``quaternion`` and
``body_rates`` for the Imu.

References
----------
RotorPy's ``Multirotor`` (Folk et al., 2023) is the peer implementation this
model is tested against; PX4 ``ControlAllocator`` for the desaturation order.

"""

import math
from dataclasses import dataclass

import numpy as np

from ..core import defaults as D
from ..core.euler import (body_to_euler_rates, euler_nearest, euler_rates_to_body,
                          quaternion_from_euler)
from ..core.airframe import GRAVITY, Airframe  # noqa: F401 - re-exported for users
from ..core.exceptions import ParameterError
from ..core.mixer import Mixer
from ..core.validation import positive
from .disturbances import NoDisturbance, SinusoidalDisturbance
from .faults import NoFault
from .plants import _PlantBase

_ZERO3 = np.zeros(3)
_ZERO_N3 = np.zeros((1, 3))
_ZERO_T3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True, eq=False)
class RotorFault:
    """
    Rotor faults from ``onset``: a lost fraction of thrust and drag, or a rotor stuck at a speed.

    Attributes
    ----------
    loss : array_like
        Lost fraction per rotor in [0, 1], (4,) or (n, 4).
    stuck : array_like of bool
        Rotors that hold ``stuck_speed`` instead of following the command, (4,) or (n, 4).
    stuck_speed : float
        rad/s.
    onset : array_like
        s, scalar or (n,).

    """

    loss: object = (0.0, 0.0, 0.0, 0.0)
    stuck: object = (False, False, False, False)
    stuck_speed: float = 0.0
    onset: object = 0.0

    def __post_init__(self):
        loss = np.asarray(self.loss, dtype=float)
        if np.any(~np.isfinite(loss)) or np.any((loss < 0) | (loss > 1)):
            raise ParameterError(f'rotor_fault.loss: expected fractions in [0, 1], '
                                 f'got {loss.tolist()}')
        object.__setattr__(self, 'loss', loss)
        object.__setattr__(self, 'stuck', np.asarray(self.stuck, dtype=bool))
        object.__setattr__(self, 'onset', np.asarray(self.onset, dtype=float))

    def active(self, t):
        """Return (n, 1) booleans: the fault acts at ``t``."""
        return (np.asarray(t) >= self.onset - 1e-12).reshape(-1, 1)


def _dynamics(c):
    """
    Return ``rhs(s, f)``: the attitude derivative with the period's constants ``c`` bound.

    ``s`` is (qx, qy, qz, qw, wx, wy, wz); ``f`` the four rotors' ``gain * speed**2``.
    """
    (d1x, d1y, d1z), (m0, m1, m2) = c['d1'], c['m']
    a = c['alloc']
    (a10, a11, a12, a13), (a20, a21, a22, a23), (a30, a31, a32, a33) = a[1], a[2], a[3]
    (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = c['J']     # floats or (n,) arrays
    (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = c['Jinv']

    def rhs(s, f):
        qx, qy, qz, qw, wx, wy, wz = s
        f0, f1, f2, f3 = f
        ox, oy, oz = wx + d1x, wy + d1y, wz + d1z
        hx = j00 * wx + j01 * wy + j02 * wz
        hy = j10 * wx + j11 * wy + j12 * wz
        hz = j20 * wx + j21 * wy + j22 * wz
        tx = a10 * f0 + a11 * f1 + a12 * f2 + a13 * f3 + m0 - (wy * hz - wz * hy)
        ty = a20 * f0 + a21 * f1 + a22 * f2 + a23 * f3 + m1 - (wz * hx - wx * hz)
        tz = a30 * f0 + a31 * f1 + a32 * f2 + a33 * f3 + m2 - (wx * hy - wy * hx)
        return (0.5 * (qw * ox - qz * oy + qy * oz), 0.5 * (qz * ox + qw * oy - qx * oz),
                0.5 * (-qy * ox + qx * oy + qw * oz), -0.5 * (qx * ox + qy * oy + qz * oz),
                i00 * tx + i01 * ty + i02 * tz, i10 * tx + i11 * ty + i12 * tz,
                i20 * tx + i21 * ty + i22 * tz)

    def rhs_diagonal(s, f):  # the same with a diagonal inertia: a third fewer operations
        qx, qy, qz, qw, wx, wy, wz = s
        f0, f1, f2, f3 = f
        ox, oy, oz = wx + d1x, wy + d1y, wz + d1z
        hx, hy, hz = j00 * wx, j11 * wy, j22 * wz
        return (0.5 * (qw * ox - qz * oy + qy * oz), 0.5 * (qz * ox + qw * oy - qx * oz),
                0.5 * (-qy * ox + qx * oy + qw * oz), -0.5 * (qx * ox + qy * oy + qz * oz),
                i00 * (a10 * f0 + a11 * f1 + a12 * f2 + a13 * f3 + m0 - (wy * hz - wz * hy)),
                i11 * (a20 * f0 + a21 * f1 + a22 * f2 + a23 * f3 + m1 - (wz * hx - wx * hz)),
                i22 * (a30 * f0 + a31 * f1 + a32 * f2 + a33 * f3 + m2 - (wx * hy - wy * hx)))
    return rhs_diagonal if c.get('diagonal') else rhs


def _steps(duration, max_step):
    """
    RK4 steps for ``duration``: steps of at most ``max_step``, with 5% of slack.

    A real-time plant's measured 1.0003 ms period takes one 1 ms-class step, not two.
    """
    return max(1, math.ceil(duration / max_step - 0.05))


def _integrate(s, r, cmd, gain, rhs, h, steps, tau):
    r"""
    Advance attitude ``s`` (7 values) by ``steps`` RK4 steps of ``h``; return ``(s, r)``.

    The rotor speeds ``r`` follow their first-order lag exactly,
    :math:`\Omega(t + h) = \Omega_c + (\Omega(t) - \Omega_c) e^{-h/\tau_m}`
    (instant for ``tau`` 0), and each RK4 stage sees the thrusts of its own instant.
    Values are floats (one run) or (n,) arrays (``h`` too, for per-run segments).
    """
    many = isinstance(cmd[0], np.ndarray)
    if tau > 0.0:
        half = np.exp(-0.5 * h / tau) if isinstance(h, np.ndarray) else math.exp(-0.5 * h / tau)
        full = half * half
    else:
        r = cmd
    if many:  # n runs: the four rotors as one (4, n) array, a few large operations
        r, cmd, gain = np.array(r), np.array(cmd), np.array(gain)
        fa = gain * r * r
    else:
        fa = [g * x * x for g, x in zip(gain, r)]
    fb = fc = fa
    hh = 0.5 * h
    h6 = h / 6.0
    for _ in range(steps):
        if tau > 0.0 and many:
            rb = cmd + (r - cmd) * half
            r = cmd + (r - cmd) * full
            fb, fc = gain * rb * rb, gain * r * r
        elif tau > 0.0:
            (r0, r1, r2, r3), (u0, u1, u2, u3), (g0, g1, g2, g3) = r, cmd, gain
            rb0, rb1 = u0 + (r0 - u0) * half, u1 + (r1 - u1) * half
            rb2, rb3 = u2 + (r2 - u2) * half, u3 + (r3 - u3) * half
            r = (u0 + (r0 - u0) * full, u1 + (r1 - u1) * full, u2 + (r2 - u2) * full,
                 u3 + (r3 - u3) * full)
            fb = (g0 * rb0 * rb0, g1 * rb1 * rb1, g2 * rb2 * rb2, g3 * rb3 * rb3)
            fc = (g0 * r[0] * r[0], g1 * r[1] * r[1], g2 * r[2] * r[2], g3 * r[3] * r[3])
        s0, s1, s2, s3, s4, s5, s6 = s  # unrolled: comprehensions cost a third of a step
        a0, a1, a2, a3, a4, a5, a6 = rhs(s, fa)
        b0, b1, b2, b3, b4, b5, b6 = rhs((s0 + hh * a0, s1 + hh * a1, s2 + hh * a2,
                                          s3 + hh * a3, s4 + hh * a4, s5 + hh * a5,
                                          s6 + hh * a6), fb)
        c0, c1, c2, c3, c4, c5, c6 = rhs((s0 + hh * b0, s1 + hh * b1, s2 + hh * b2,
                                          s3 + hh * b3, s4 + hh * b4, s5 + hh * b5,
                                          s6 + hh * b6), fb)
        d0, d1, d2, d3, d4, d5, d6 = rhs((s0 + h * c0, s1 + h * c1, s2 + h * c2, s3 + h * c3,
                                          s4 + h * c4, s5 + h * c5, s6 + h * c6), fc)
        s = (s0 + h6 * (a0 + 2.0 * (b0 + c0) + d0), s1 + h6 * (a1 + 2.0 * (b1 + c1) + d1),
             s2 + h6 * (a2 + 2.0 * (b2 + c2) + d2), s3 + h6 * (a3 + 2.0 * (b3 + c3) + d3),
             s4 + h6 * (a4 + 2.0 * (b4 + c4) + d4), s5 + h6 * (a5 + 2.0 * (b5 + c5) + d5),
             s6 + h6 * (a6 + 2.0 * (b6 + c6) + d6))
        fa = fc
    return s, r


def euler_nearest_array(q, prediction):
    """
    Vectorised :func:`~dtdo_attitude.core.euler.euler_nearest` for n runs, q (n, 4) x, y, z, w.

    The same rule (tested equal, gimbal lock included): of the two ZYX solutions
    and their 2 pi wraps, the one nearest ``prediction`` (n, 3); at pitch +-pi/2,
    where only roll -+ yaw is defined, the prediction's split. A twin kept for
    speed: BENCHMARKS.md, "Kernels kept twice".
    """
    x, y, z, w = q.T
    s = np.clip(2.0 * (w * y - z * x), -1.0, 1.0)
    pitch = np.arcsin(s)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    two_pi = 2.0 * np.pi
    pr, pp, py = prediction.T

    def near(angle, target):
        return angle + two_pi * np.round((target - angle) / two_pi)

    a = np.stack([near(roll, pr), near(pitch, pp), near(yaw, py)], axis=1)
    b = np.stack([near(roll + np.pi, pr), near(np.pi - pitch, pp), near(yaw + np.pi, py)],
                 axis=1)
    pick_b = np.sum((b - prediction) ** 2, 1) < np.sum((a - prediction) ** 2, 1)
    out = np.where(pick_b[:, None], b, a)
    lock = 1.0 - np.abs(s) < 1e-12
    if lock.any():
        sign = np.where(s > 0, 1.0, -1.0)
        target = pr - sign * py
        delta = near(2.0 * np.arctan2(x, w), target) - target
        split = np.stack([pr + 0.5 * delta, near(pitch, pp), py - sign * 0.5 * delta], axis=1)
        out = np.where(lock[:, None], split, out)
    return out


def body_to_euler_rates_array(attitude, body_rates):
    """Vectorised :func:`~dtdo_attitude.core.euler.body_to_euler_rates` (n, 3)."""
    from ..core.euler import COS_PITCH_FLOOR

    sr, cr = np.sin(attitude[:, 0]), np.cos(attitude[:, 0])
    cp, sp = np.cos(attitude[:, 1]), np.sin(attitude[:, 1])
    cp = np.where(np.abs(cp) < COS_PITCH_FLOOR, np.copysign(COS_PITCH_FLOOR, cp), cp)
    p, q, r = body_rates.T
    wv = (q * sr + r * cr) / cp
    return np.stack([p + wv * sp, q * cr - r * sr, wv], axis=1)


def _lazy(name, doc):
    """Return a property for the state array ``name``, built from the pending one-run step."""
    key = '_' + name

    def get(self):
        if self._pending is not None:
            self._materialize()
        return self.__dict__[key]

    def put(self, value):
        if self._pending is not None:
            self._materialize()
        self.__dict__[key] = value

    return property(get, put, doc=doc)


class RigidBodyPlant(_PlantBase):
    """
    The rigid-body quadrotor of :mod:`dtdo_attitude.sim.rigid_body`, n runs at once.

    Parameters
    ----------
    model : QuadModel
        Turns the commanded U (control units) into a moment (``model.torque``).
    airframe : Airframe
        The true vehicle.
    disturbance, fault
        As for the paper's plants: the fault acts on U before the mixer, the
        disturbance adds :math:`d_1` to the body rates in the kinematics and
        :math:`J d_2` to the moment.
    rotor_fault : RotorFault, optional
    max_step : float
        Largest RK4 step (s).
    n : int
        Runs.
    motor_time_constant : float or None
        Overrides the airframe's (a plant whose motors differ from the model's).
    inertia_scale : float or array (n,)
        True inertia / the airframe's, per run.

    Notes
    -----
    One run stepped at a time (a real-time plant: 1000 calls a second) keeps its
    state in plain floats between calls; the state arrays below are built from
    them when read (and at least every ``_MATERIALIZE_EVERY`` steps, so that the
    Euler angles' branch follows the motion as it does offline, where one call is
    one 10 ms control period). The same values either way: a test compares them.

    """

    _pending = None  # the one-run step whose arrays are not built yet (floats), or None
    _MATERIALIZE_EVERY = 10
    quaternion = _lazy('quaternion', 'Attitude quaternions (n, 4), x y z w, body to world.')
    body_rates = _lazy('body_rates', 'Body angular velocity (n, 3), rad/s, FLU.')
    rotor_speeds = _lazy('rotor_speeds', 'Rotor speeds (n, 4), rad/s.')
    attitude = _lazy('attitude', 'ZYX Euler angles (n, 3), rad, continuous.')
    rates = _lazy('rates', 'Euler-angle rates (n, 3), rad/s.')
    applied_moment = _lazy('applied_moment', 'Body moment the rotors made (n, 3), N m.')
    last_disturbance = _lazy('last_disturbance', 'Lumped disturbance of the last step, U units.')

    def __init__(self, model, airframe, disturbance=None, fault=None, rotor_fault=None,
                 max_step=D.INTEGRATION_STEP, n=1, motor_time_constant=None, inertia_scale=1.0):
        self.airframe = airframe
        self.max_step = positive('integration_step', max_step)
        tau = airframe.motor_time_constant if motor_time_constant is None else \
            positive('plant.motor_time_constant', motor_time_constant, allow_zero=True)
        self.motor_time_constant = tau
        self.rotor_fault = rotor_fault
        scale = np.broadcast_to(np.asarray(inertia_scale, dtype=float), (int(n),))
        if np.any(~np.isfinite(scale)) or np.any(scale <= 0):
            raise ParameterError(f'plant.inertia_scale: expected positive values, '
                                 f'got {scale.tolist()}')
        self._J = scale[:, None, None] * airframe.inertia_matrix          # (n, 3, 3)
        self._Jinv = np.linalg.inv(self._J)
        self._J_list, self._Jinv_list = self._J[0].tolist(), self._Jinv[0].tolist()
        self._diagonal = not np.any(self._J * (1.0 - np.eye(3)))  # no products of inertia
        self.mixer = Mixer(airframe)
        self._alloc_list = self.mixer._alloc_list
        self._alloc = self.mixer.alloc
        arm = model.arm_length
        self._torque_per_unit = np.array([arm, arm, 1.0])  # QuadModel.torque: (l U1, l U2, U3)
        super().__init__(model, disturbance, fault, n, 1.0)
        # Euler-angle accelerations per unit of U, for last_disturbance (control units).
        self.beta = np.asarray(model.beta, dtype=float)

    def reset(self, attitude=None, rates=None, time=0.0):
        """Set the attitude (Euler angles) and rates (Euler rates), rotors at hover."""
        super().reset(attitude, rates, time)
        self.quaternion = np.array([quaternion_from_euler(*a) for a in self.attitude])
        self.body_rates = np.array([euler_rates_to_body(a, r)
                                    for a, r in zip(self.attitude, self.rates)])
        self.rotor_speeds = np.full((self.n, 4), self.airframe.hover_speed)
        self.saturated = np.zeros(self.n, dtype=int)
        self.applied_moment = np.zeros((self.n, 3))
        self._t = self.time
        self._mixed = (None, None)

    def freeze(self, runs):
        """Park diverged ``runs`` level, at rest, rotors at hover."""
        super().freeze(runs)
        self.quaternion[runs] = (0.0, 0.0, 0.0, 1.0)
        self.body_rates[runs] = 0.0
        self.rotor_speeds[runs] = self.airframe.hover_speed

    def allocate(self, moment, attitude):
        """
        Return rotor thrusts (n, 4) for ``moment`` (n, 3) with hover thrust, and a saturation flag.

        PX4's order with air-mode off (:class:`~dtdo_attitude.core.mixer.Mixer`,
        the one the controller also knows): roll and pitch first, the collective
        lowered to make room for them, yaw cut first. A tumbling vehicle so keeps
        its roll and pitch authority, as on hardware, instead of sitting on full
        collective with none.
        """
        return self.mixer.allocate(moment, attitude)

    def _allocate_one(self, moment, roll, pitch):
        """:meth:`allocate` for one run in plain floats (tested equal); returns (f, saturated)."""
        return self.mixer.allocate_one(moment, roll, pitch)

    def advance(self, command, duration=None, previous=None, switch=0.0):
        """Hold U ``command`` (n, 3) for ``duration``; a delayed command switches at ``switch``."""
        duration, u, old = self._period(command, duration, previous)
        if duration == 0.0:
            return
        if self.n == 1 and type(switch) is float and switch == 0.0:  # no delay: one hold
            self._hold(u, duration)
            self.time += duration
            self._t = self.time
            return
        sw = np.clip(np.broadcast_to(np.asarray(switch, dtype=float), (self.n,)), 0.0, duration)
        if np.any(sw > 0.0):  # the delayed command first, for each run's own switch time
            self._hold(old, sw if self.n > 1 else float(sw[0]))
            self._hold(u, duration - sw if self.n > 1 else duration - float(sw[0]))
        else:
            self._hold(u, duration)
        self.time += duration
        self._t = self.time

    def _hold(self, u, duration):
        if self.n == 1:
            return self._hold_one(u, float(duration))
        return self._hold_general(u, duration)

    def _hold_general(self, u, duration):
        t = np.full(self.n, self._t)
        eff = self.fault.effective(u, t) + _ZERO3
        key = eff.tobytes()
        if key != self._mixed[0]:
            # A new moment to mix. A real-time plant steps 10 physics steps per command: the
            # mixer (and its hover-thrust tilt term) updates with the command, as an ESC
            # chain that takes a new set point per command would.
            f, sat = self.allocate(eff * self._torque_per_unit, self.attitude)
            self.saturated += sat
            self._mixed = (key, f)
        f = self._mixed[1]
        af = self.airframe
        cmd = np.sqrt(f / af.k_f)
        gain = np.full((self.n, 4), af.k_f)
        if self.rotor_fault is not None:
            on = self.rotor_fault.active(t)
            gain = gain * np.where(on, 1.0 - self.rotor_fault.loss, 1.0)
            cmd = np.where(on & self.rotor_fault.stuck, self.rotor_fault.stuck_speed, cmd)
        d1, d2 = (d + _ZERO_N3[:self.n] for d in self.disturbance.both(t))   # full (n, 3)
        m_ext = np.einsum('nij,nj->ni', self._J, d2) if d2.any() else d2
        steps = _steps(np.max(duration), self.max_step)
        h = duration / steps                                  # float, or (n,) per-run segments
        one = self.n == 1
        pick = (lambda a: a[0].tolist()) if one else (lambda a: list(a.T))
        # The drag moment scales with the same lost fraction as the thrust (same k ratio).
        c = {'d1': pick(d1), 'm': pick(m_ext), 'alloc': self._alloc_list,
             'J': self._J_list if one else self._J.transpose(1, 2, 0),
             'Jinv': self._Jinv_list if one else self._Jinv.transpose(1, 2, 0),
             'diagonal': self._diagonal}
        s, r = _integrate(pick(self.quaternion) + pick(self.body_rates), pick(self.rotor_speeds),
                          pick(cmd), pick(gain), _dynamics(c), h, steps,
                          self.motor_time_constant)
        arr = np.array([s]) if one else np.stack(s, axis=1)
        q = arr[:, 0:4]
        self.quaternion = q / np.linalg.norm(q, axis=1, keepdims=True)
        self.body_rates = arr[:, 4:7]
        self.rotor_speeds = np.array([r]) if one else np.stack(r, axis=1)
        self.applied_moment = (self._alloc[1:] @ (gain * self.rotor_speeds ** 2).T).T
        if one:
            a = euler_nearest(tuple(self.quaternion[0].tolist()), tuple(self.attitude[0]))
            self.attitude = np.array([a])
            self.rates = np.array([body_to_euler_rates(a, self.body_rates[0])])
        else:
            self.attitude = euler_nearest_array(self.quaternion, self.attitude)
            self.rates = body_to_euler_rates_array(self.attitude, self.body_rates)
        self.last_disturbance = self._lumped(u, eff, d2)
        self._t = self._t + np.max(duration)

    def _hold_one(self, u, duration):
        """
        :meth:`_hold_general` for one run, in plain floats.

        The same equations and steps (tested equal to 1e-12): a real-time plant calls
        this 1000 times a second and an offline run 100 times per simulated second, and
        numpy's per-call cost on 3- and 4-vectors was most of their CPU. The mixer and
        the dynamics' constants are cached while the command, the fault's output and
        the rotor fault's state stay the same.
        """
        t = self._t
        if self._pending is not None and self._pending[-1] >= self._MATERIALIZE_EVERY:
            self._materialize()
        dist = self.disturbance
        sines = type(dist) is SinusoidalDisturbance and dist.amplitudes.ndim == 1
        tt = np.full(1, t) if type(self.fault) is not NoFault or self.rotor_fault or \
            (type(dist) is not NoDisturbance and not sines) else None
        eff = u if type(self.fault) is NoFault else self.fault.effective(u, tt) + _ZERO3
        key = ('one', eff.tobytes())  # never equal to the general path's keys
        af = self.airframe
        if key != self._mixed[0]:  # a new moment to mix (as the general path: see there)
            tq = self._torque_per_unit
            e = eff[0].tolist()
            f, sat = self._allocate_one((e[0] * tq[0], e[1] * tq[1], e[2] * tq[2]),
                                        *self.attitude[0, :2].tolist())
            self.saturated += sat
            self._mixed = (key, f, [math.sqrt(v / af.k_f) for v in f],
                           self._constants(_ZERO3, _ZERO3))
        _, _, cmd, rhs = self._mixed
        gain = [af.k_f] * 4
        rf = self.rotor_fault
        if rf is not None and bool(rf.active(tt)[0, 0]):
            loss = np.broadcast_to(rf.loss, (1, 4))[0].tolist()
            stuck = np.broadcast_to(rf.stuck, (1, 4))[0].tolist()
            gain = [g * (1.0 - x) for g, x in zip(gain, loss)]
            cmd = [rf.stuck_speed if st else c for c, st in zip(cmd, stuck)]
        d2 = None
        if sines:  # the paper's sines in floats: numpy's per-call cost was most of them
            v = dist.scalar(t)
            d1 = (v, v, v) if dist.d1_enabled else _ZERO_T3
            d2 = (v, v, v) if dist.d2_enabled else _ZERO_T3
            if v != 0.0 and (dist.d1_enabled or dist.d2_enabled):
                j = self._J_list
                rhs = self._constants_floats(d1, tuple(row[0] * d2[0] + row[1] * d2[1]
                                                       + row[2] * d2[2] for row in j))
        elif type(dist) is not NoDisturbance:
            d1, d2 = (d + _ZERO_N3 for d in dist.both(tt))
            if d1.any() or d2.any():
                rhs = self._constants(d1[0], self._J[0] @ d2[0])
            d2 = tuple(d2[0].tolist())
        steps = _steps(duration, self.max_step)
        pending = self._pending  # None if the mixer above read the attitude (built it)
        if pending is None:
            state = self.quaternion[0].tolist() + self.body_rates[0].tolist()
            speeds = self.rotor_speeds[0].tolist()
        else:
            state, speeds = list(pending[0] + pending[1]), pending[2]
        s, r = _integrate(state, speeds, cmd, gain, rhs, duration / steps,
                          steps, self.motor_time_constant)
        n = math.sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2] + s[3] * s[3])
        q = (s[0] / n, s[1] / n, s[2] / n, s[3] / n)
        self._pending = (q, (s[4], s[5], s[6]), r, gain, u, eff, d2,
                         1 if pending is None else pending[-1] + 1)
        self._t = self._t + duration

    def latest(self):
        """Return ``(quaternion, body_rates)`` of run 0 as tuples, without building arrays."""
        p = self._pending
        if p is not None:
            return p[0], p[1]
        return tuple(self.quaternion[0].tolist()), tuple(self.body_rates[0].tolist())

    def _materialize(self):
        """Build the state arrays from the pending one-run step (what :meth:`_hold_one` left)."""
        q, w, r, gain, u, eff, d2, _ = self._pending
        self._pending = None
        d = self.__dict__
        a = self._alloc_list
        f0, f1, f2, f3 = (g * v * v for g, v in zip(gain, r))
        d['_applied_moment'] = np.array([[a[i][0] * f0 + a[i][1] * f1 + a[i][2] * f2
                                          + a[i][3] * f3 for i in (1, 2, 3)]])
        d['_quaternion'] = np.array([q])
        d['_body_rates'] = np.array([w])
        d['_rotor_speeds'] = np.array([r])
        att = euler_nearest(q, tuple(d['_attitude'][0].tolist()))
        d['_attitude'] = np.array([att])
        d['_rates'] = np.array([body_to_euler_rates(att, w)])
        d['_last_disturbance'] = np.zeros((1, 3)) if d2 is None and eff is u else \
            self._lumped(u, eff, _ZERO_N3 if d2 is None else np.array([d2]))

    def _constants(self, d1, m_ext):
        """Return the one-run ``rhs`` with the period's constants bound (arrays)."""
        return self._constants_floats(tuple(d1.tolist()), tuple(m_ext.tolist()))

    def _constants_floats(self, d1, m_ext):
        """Return the one-run ``rhs`` with the period's constants bound (3-tuples)."""
        return _dynamics({'d1': d1, 'm': m_ext, 'alloc': self._alloc_list, 'J': self._J_list,
                          'Jinv': self._Jinv_list, 'diagonal': self._diagonal})
