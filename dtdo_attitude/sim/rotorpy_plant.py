r"""
A peer's physics as a plant: RotorPy's ``Multirotor`` (rotorpy 3.0.0, pinned) behind our interface.

``plant: rotorpy`` flies RotorPy's own equations, not ours: its state derivative
(``Multirotor._s_dot_fn``: the rigid body with the gyroscopic term, first-order
motors of time constant ``tau_m``, rotor drag and induced inflow, parasitic drag,
translational motion), and its ``cmd_ctbm`` allocation from a collective thrust
and body moments to rotor speeds, clipped to the rotor limits. Only the
integrator is ours: classic RK4 over whole steps of at most ``integration_step``
(RotorPy's own ``step`` calls ``scipy.integrate.solve_ivp`` per call, 1-3 ms
here: too slow for a 1 kHz real-time plant). A real-time plant steps it in whole
``integration_step`` steps (its ``whole_step``): the Imu samples and the commands
fall on that grid.

The vehicle is RotorPy's own parameter set where ``rotorpy.vehicle`` names one
(``crazyflie``, ``hummingbird``: drag coefficients included), or the airframe's
physics in RotorPy's format with the drag terms zero (``rotorpy.vehicle: ''``).

The command U (control units) becomes the moment :math:`(l U_1, l U_2, U_3)` N m
(``QuadModel.torque``, after the fault, as on our plants) and the collective
:math:`m g / (\cos\phi \cos\theta)` (the tilt floored at 0.3), held until the next
command. A disturbance acts as :math:`d_2` on the angular acceleration; the
kinematic :math:`d_1` has no place in RotorPy's state and is refused.
"""

import math

import numpy as np

from .plants import _PlantBase
from ..core.euler import (body_to_euler_rates, euler_nearest, euler_rates_to_body,
                          quaternion_from_euler)
from ..core.exceptions import ScenarioError

VEHICLES = ('', 'crazyflie', 'hummingbird')


def rotorpy_params(airframe, vehicle=''):
    """
    Return RotorPy ``quad_params``: RotorPy's own for ``vehicle``, else ``airframe``'s physics.

    Raises ScenarioError for a vehicle RotorPy does not ship.
    """
    if vehicle:
        if vehicle not in VEHICLES:
            raise ScenarioError(f'rotorpy.vehicle: expected one of {list(VEHICLES)}, '
                                f'got {vehicle!r}')
        import importlib
        module = importlib.import_module(f'rotorpy.vehicles.{vehicle}_params')
        return dict(module.quad_params)
    ixx, iyy, izz, ixy, ixz, iyz = airframe.inertia
    xy = airframe.rotor_positions
    return {'mass': airframe.mass, 'Ixx': ixx, 'Iyy': iyy, 'Izz': izz, 'Ixy': ixy,
            'Iyz': iyz, 'Ixz': ixz, 'num_rotors': 4,
            'rotor_pos': {f'r{i + 1}': np.array([x, y, 0.0]) for i, (x, y) in enumerate(xy)},
            'rotor_directions': np.asarray(airframe.directions, dtype=float),
            'rI': np.zeros(3), 'c_Dx': 0.0, 'c_Dy': 0.0, 'c_Dz': 0.0,
            'k_eta': airframe.k_f, 'k_m': airframe.k_m, 'k_d': 0.0, 'k_z': 0.0, 'k_h': 0.0,
            'k_flap': 0.0, 'tau_m': max(airframe.motor_time_constant, 1e-4),
            'rotor_speed_min': airframe.w_min, 'rotor_speed_max': airframe.w_max,
            'motor_noise_std': 0.0, 'k_w': 1.0, 'k_v': 10.0, 'kp_att': 544.0,
            'kd_att': 46.64}


class RotorPyPlant(_PlantBase):
    """
    One vehicle of RotorPy's ``Multirotor``, stepped by :meth:`advance` (one run).

    Parameters
    ----------
    model : QuadModel
        Turns U (control units) into a moment, as on every plant.
    airframe : Airframe
        The vehicle's physics (used when ``vehicle`` is empty).
    vehicle : str
        ``crazyflie`` or ``hummingbird``: RotorPy's own parameter set, drag included.
    disturbance, fault
        As for the other plants (the fault acts on U; ``d_2`` on the acceleration).
    max_step : float
        Largest RK4 step (s).
    motor_time_constant_scale : float
        RotorPy's own vehicle: its motor time constant times this.

    """

    def __init__(self, model, airframe, vehicle='', disturbance=None, fault=None,
                 max_step=1e-3, motor_time_constant_scale=1.0):
        import rotorpy.vehicles.multirotor as rp

        self.params = rotorpy_params(airframe, vehicle)
        if vehicle:  # the airframe's own already carries the scale
            self.params['tau_m'] *= float(motor_time_constant_scale)
        self.vehicle_name = vehicle
        self.max_step = self.whole_step = float(max_step)  # ImuStream steps it whole
        self.peer = rp.Multirotor(self.params, control_abstraction='cmd_ctbm',
                                  aero=bool(vehicle))
        self._pack = rp.Multirotor._pack_state
        self.mass = float(self.params['mass'])
        self._w_lim = (float(self.params['rotor_speed_min']),
                       float(self.params['rotor_speed_max']))
        self._g = float(self.peer.g)
        self._hover = math.sqrt(self.mass * self._g / (4.0 * float(self.params['k_eta'])))
        self.saturated = np.zeros(1, dtype=int)
        super().__init__(model, disturbance, fault, 1, 1.0)

    def reset(self, attitude=None, rates=None, time=0.0):
        """Set the attitude and Euler rates, at rest in position, rotors at hover."""
        super().reset(attitude, rates, time)
        att = tuple(self.attitude[0].tolist())
        body = euler_rates_to_body(att, tuple(self.rates[0].tolist()))
        self._s = self._pack({'x': np.zeros(3), 'v': np.zeros(3),
                              'q': np.array(quaternion_from_euler(*att)),
                              'w': np.array(body), 'wind': np.zeros(3),
                              'rotor_speeds': np.full(4, self._hover)})
        self.saturated = np.zeros(1, dtype=int)

    def latest(self):
        """Return ``(quaternion xyzw, body rates)`` as tuples (RotorPy's state)."""
        s = self._s
        return tuple(s[6:10].tolist()), tuple(s[10:13].tolist())

    @property
    def rotor_speeds(self):
        """Give the rotor speeds (1, 4), rad/s."""
        return self._s[16:20][None].copy()

    def advance(self, command, duration=None, previous=None, switch=0.0):
        """Hold U ``command`` for ``duration`` (T0 by default); a delayed one from ``switch``."""
        duration, u, old = self._period(command, duration, previous)
        sw = float(np.max(switch)) if np.any(np.asarray(switch) > 0.0) else 0.0
        if sw > 0.0:
            self._hold(old, min(sw, duration))
            self._hold(u, max(duration - sw, 0.0))
        else:
            self._hold(u, duration)

    def _speeds(self, eff):
        """
        Allocate as RotorPy's cmd_ctbm does: U ``eff``'s moment and the tilted hover thrust.

        Returns the rotor speed commands and whether the rotor limits cut them.
        """
        roll, pitch = self.attitude[0, :2].tolist()
        thrust = self.mass * self._g / max(math.cos(roll) * math.cos(pitch), 0.3)
        moment = np.array(self.model.torque(tuple(eff[0].tolist())))
        raw = self.peer.get_cmd_motor_speeds(None, {'cmd_thrust': thrust, 'cmd_moment': moment})
        cmd = np.clip(raw, *self._w_lim)
        return cmd, bool(np.any(cmd != raw))

    def _hold(self, u, duration):
        if duration <= 0.0:
            return
        t = np.full(1, self.time)
        eff = self.fault.effective(u, t) + 0.0
        d1, d2 = self.disturbance.both(t)
        if np.any(d1):
            raise ScenarioError('disturbance: plant rotorpy takes d2 (an angular '
                                'acceleration) only; disable d1')
        cmd, clipped = self._speeds(eff)
        self.saturated += int(clipped)
        extra = np.zeros(20)
        extra[10:13] = np.broadcast_to(d2, (1, 3))[0]
        f = self.peer._s_dot_fn
        steps = max(1, int(math.ceil(duration / self.max_step - 1e-9)))
        h = duration / steps
        s = self._s
        for _ in range(steps):  # RK4 on RotorPy's state derivative
            k1 = f(0.0, s, cmd) + extra
            k2 = f(0.0, s + 0.5 * h * k1, cmd) + extra
            k3 = f(0.0, s + 0.5 * h * k2, cmd) + extra
            k4 = f(0.0, s + h * k3, cmd) + extra
            s = s + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
            s[6:10] /= np.linalg.norm(s[6:10])
        self._s = s
        q, w = self.latest()
        att = euler_nearest(q, tuple(self.attitude[0].tolist()))
        self.attitude = np.array([att])
        self.rates = np.array([body_to_euler_rates(att, w)])
        self.last_disturbance = self._lumped(u, eff, np.broadcast_to(d2, (1, 3)))
        self.time += duration


__all__ = ['RotorPyPlant', 'VEHICLES', 'rotorpy_params']
