r"""
What four rotors can deliver: PX4's mixer with air-mode off, for the plant and the controller.

Each axis's ``command_limit`` is the moment that axis alone can add around
hover (:meth:`~dtdo_attitude.core.airframe.Airframe.moment_limits`). Asked for
several at once the rotors give less: on an X quadrotor roll and pitch share
every rotor, and yaw takes what they leave. The mixer here is the one the
rigid-body plant flies (:class:`~dtdo_attitude.sim.rigid_body.RigidBodyPlant`),
written once: roll and pitch first, scaled down together when even a rotor's
whole range cannot hold them; the collective thrust lowered (never raised above
the hover demand :math:`m g / (\cos\phi \cos\theta)`) to make room for them, and
raised at the bottom of the range as far as they need; yaw last, cut first.

The controller records as flown what the rotors deliver
(:meth:`Mixer.deliverable`), not the per-axis limited command: its prediction
of the state at the next tick, and its observer, then see the vehicle's real
authority. A stack that delivers the Imu in bursts flies ticks on the
prediction alone, and there a command recorded as delivered that was not
carries the vehicle off (``docs/timing.md``).

References
----------
PX4 ``ControlAllocationSequentialDesaturation`` (``MC_AIRMODE`` 0: roll and
pitch, then the collective, then yaw), ``src/modules/control_allocator``.

"""

import math

import numpy as np

from .airframe import GRAVITY

MIN_TILT = 0.3  # cos(roll) cos(pitch) below this asks no more thrust (a tumbling vehicle)


class Mixer:
    """
    The air-mode-off mixer of an :class:`~dtdo_attitude.core.airframe.Airframe`.

    :meth:`allocate` (arrays of runs) and :meth:`allocate_one` (plain floats, the
    twin a real-time plant calls 1000 times a second: ``bench/twins.py``) are
    tested equal.
    """

    def __init__(self, airframe):
        self.airframe = airframe
        self.alloc = airframe.allocation
        self.alloc_inv = np.linalg.inv(self.alloc)
        self._alloc_list = self.alloc.tolist()
        self._inv_list = self.alloc_inv.tolist()
        self.f_min = airframe.k_f * airframe.w_min ** 2
        self.f_max = airframe.k_f * airframe.w_max ** 2
        self._weight = airframe.mass * GRAVITY

    def allocate(self, moment, attitude):
        """
        Return rotor thrusts (n, 4) for ``moment`` (n, 3, N m) and a saturation flag (n,).

        ``attitude`` (n, 3) Euler angles set the hover demand (roll and pitch).
        """
        f, s_rp, s_y, lowered = self._mix(moment, attitude)
        return f, (s_rp < 1.0) | (s_y < 1.0) | lowered

    def _mix(self, moment, attitude):
        """Return (thrusts, roll-pitch scale, yaw scale, collective lowered) of runs."""
        with np.errstate(over='ignore'):  # a tiny share over a range is inf, then cut to 1
            return self._mix_runs(moment, attitude)

    def _mix_runs(self, moment, attitude):
        tilt = np.maximum(np.cos(attitude[:, 0]) * np.cos(attitude[:, 1]), MIN_TILT)
        thrust = self._weight / tilt
        inv = self.alloc_inv
        per_thrust = inv[:, 0]                                   # rotor thrust per N, (4,)
        f_rp = moment[:, 0:1] * inv[:, 1] + moment[:, 1:2] * inv[:, 2]
        f_y = moment[:, 2:3] * inv[:, 3]
        lo, hi = self.f_min, self.f_max
        spread = f_rp.max(axis=1) - f_rp.min(axis=1)
        s_rp = np.minimum(1.0, np.divide(hi - lo, spread, out=np.ones_like(spread),
                                         where=spread > 0))[:, None]
        f_rp = s_rp * f_rp
        # The collective that fits: (T v_i + rp_i) in [lo, hi] on every rotor.
        top = ((hi - f_rp) / per_thrust).min(axis=1)
        bottom = ((lo - f_rp) / per_thrust).max(axis=1)
        collective = np.maximum(np.minimum(thrust, top), bottom)
        base = collective[:, None] * per_thrust + f_rp
        room = np.where(f_y > 0, hi - base, lo - base)
        up = np.divide(room, f_y, out=np.full(f_y.shape, np.inf), where=f_y != 0)
        s_y = np.clip(up.min(axis=1), 0.0, 1.0)[:, None]
        f = np.clip(base + s_y * f_y, lo, hi)
        return f, s_rp[:, 0], s_y[:, 0], collective < thrust * (1 - 1e-12)

    def allocate_one(self, moment, roll, pitch):
        """Return :meth:`allocate` for one run in plain floats: (thrusts, saturated)."""
        f, s_rp, s_y, lowered = self._mix_one(moment, roll, pitch)
        return f, s_rp < 1.0 or s_y < 1.0 or lowered

    def _mix_one(self, moment, roll, pitch):
        """Return (thrusts, roll-pitch scale, yaw scale, collective lowered) of one run."""
        tilt = max(math.cos(roll) * math.cos(pitch), MIN_TILT)
        thrust = self._weight / tilt
        inv = self._inv_list
        mx, my, mz = moment
        f_rp = [mx * inv[i][1] + my * inv[i][2] for i in range(4)]
        f_y = [mz * inv[i][3] for i in range(4)]
        lo, hi = self.f_min, self.f_max
        spread = max(f_rp) - min(f_rp)
        s_rp = min(1.0, (hi - lo) / spread) if spread > 0 else 1.0
        f_rp = [s_rp * v for v in f_rp]
        top = min((hi - f_rp[i]) / inv[i][0] for i in range(4))
        bottom = max((lo - f_rp[i]) / inv[i][0] for i in range(4))
        collective = max(min(thrust, top), bottom)
        base = [collective * inv[i][0] + f_rp[i] for i in range(4)]
        s_y = 1.0
        for b, e in zip(base, f_y):
            if e != 0:
                s_y = min(s_y, ((hi - b) if e > 0 else (lo - b)) / e)
        s_y = min(max(s_y, 0.0), 1.0)
        f = [min(max(b + s_y * e, lo), hi) for b, e in zip(base, f_y)]
        return f, s_rp, s_y, collective < thrust * (1 - 1e-12)

    def deliverable(self, moment, roll, pitch):
        """
        Return the moment (N m, 3-tuple) the rotors deliver for ``moment`` at this tilt.

        ``moment`` itself, exactly, when they deliver it whole (a lowered collective
        costs thrust, not moment).
        """
        f, s_rp, s_y, _ = self._mix_one(moment, roll, pitch)
        if s_rp == 1.0 and s_y == 1.0:  # exact: the scales are 1.0 unless a rotor is short
            return tuple(moment)
        a = self._alloc_list
        return tuple(sum(a[row][i] * f[i] for i in range(4)) for row in (1, 2, 3))

    def deliverable_array(self, moment, attitude):
        """
        Return :meth:`deliverable` for runs: ``moment`` (n, 3) and ``attitude`` (n, 3).

        Also whether each run's moment was delivered whole ((n,) bool).
        """
        f, s_rp, s_y, _ = self._mix(moment, attitude)
        whole = (s_rp == 1.0) & (s_y == 1.0)  # exact, as in deliverable
        return np.where(whole[:, None], moment, f @ self.alloc[1:].T), whole


__all__ = ['MIN_TILT', 'Mixer']
