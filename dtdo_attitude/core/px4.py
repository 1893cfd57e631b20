r"""
PX4's frames, clock and torque normalization, ROS-free (``px4_bridge`` converts with these).

Frames. PX4 attitudes rotate body FRD to world NED (``q`` = w, x, y, z); ROS
(REP-103) rotates body FLU to world ENU (x, y, z, w). With
:math:`q_{ENU\leftarrow NED}` the half turn about :math:`(1, 1, 0)/\sqrt 2` and
:math:`q_{FRD\leftarrow FLU}` the half turn about x,

.. math::

    q_{ENU\leftarrow FLU} = q_{ENU\leftarrow NED} \otimes q_{NED\leftarrow FRD}
    \otimes q_{FRD\leftarrow FLU},

and body vectors (rates, moments) map as :math:`(x, -y, -z)` both ways.

Normalization. PX4's allocator (``ControlAllocationPseudoInverse``) flies a
normalized torque :math:`\tau_n \in [-1, 1]^3`: the actuators are
:math:`u = M_n \tau_n + M_n^T T_n` with :math:`M_n` the pseudo-inverse of the
effectiveness :math:`E` built from the ``CA_ROTORi_*`` parameters
(``ActuatorEffectivenessRotors``: moment :math:`c_T\, p \times a - c_T k_M a`,
thrust :math:`c_T a`), its roll and pitch columns divided by the larger of their
norms over :math:`\sqrt{n/2}`, its yaw column by its largest entry. The moment the
vehicle makes is its own effectiveness :math:`E_v` (true rotor positions, thrust
and drag moment per unit actuator) times :math:`u`, so the torque PX4 must be sent
for a moment :math:`m` is the solution of :math:`E_v M_n \tau_n = m - E_v M_n^T T_n`.

References
----------
PX4-Autopilot main 02e73e3b6f: ``src/lib/control_allocation/control_allocation/
ControlAllocationPseudoInverse.cpp``, ``src/modules/control_allocator/
VehicleActuatorEffectiveness/ActuatorEffectivenessRotors.cpp``,
``ROMFS/px4fmu_common/init.d-posix/airframes/10040_sihsim_quadx``,
``src/modules/simulation/simulator_sih/sih.cpp``.

"""

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from .exceptions import ParameterError

_H = math.sqrt(0.5)
_Q_ENU_NED = (0.0, _H, _H, 0.0)  # w, x, y, z
_Q_FRD_FLU = (0.0, 1.0, 0.0, 0.0)


def _mul(a, b):
    """Hamilton product of quaternions (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def _conj(q):
    return (q[0], -q[1], -q[2], -q[3])


def ned_frd_to_enu_flu(q_wxyz):
    """Return ROS's quaternion (x, y, z, w: FLU to ENU) of PX4's ``q`` (w, x, y, z: FRD to NED)."""
    w, x, y, z = _mul(_mul(_Q_ENU_NED, tuple(float(v) for v in q_wxyz)), _Q_FRD_FLU)
    return (x, y, z, w) if w >= 0.0 else (-x, -y, -z, -w)


def enu_flu_to_ned_frd(q_xyzw):
    """Return PX4's quaternion (w, x, y, z: FRD to NED) of ROS's ``q`` (x, y, z, w: FLU to ENU)."""
    x, y, z, w = (float(v) for v in q_xyzw)
    q = _mul(_mul(_conj(_Q_ENU_NED), (w, x, y, z)), _conj(_Q_FRD_FLU))
    return q if q[0] >= 0.0 else tuple(-v for v in q)


def frd_flu(v):
    """Map a body vector FRD <-> FLU (the same map both ways): (x, -y, -z)."""
    return (float(v[0]), -float(v[1]), -float(v[2]))


def attitude_setpoint(angles):
    """
    Return PX4's ``q_d`` (w, x, y, z: FRD to NED) of a reference's ZYX angles (rad, ENU / FLU).

    The angles are the controller's (``attitude_reference``: roll, pitch, yaw of the
    FLU body in ENU); PX4's ``vehicle_attitude_setpoint`` takes the same rotation in
    its frames.
    """
    from .euler import quaternion_from_euler

    return enu_flu_to_ned_frd(quaternion_from_euler(*(float(a) for a in angles)))


def altitude_hold(altitude, climb_rate, target, hover, kp, kd, ceiling=0.95):
    r"""
    Return the normalized collective of a PD on altitude, clipped to [0, ceiling].

    .. math:: T = T_h + k_p (h^* - h) - k_d \dot h

    ``altitude`` and ``climb_rate`` are up-positive (m, m/s). A non-finite
    collective returns ``hover`` (clipped): a bad odometry sample never reaches
    PX4 as thrust.
    """
    collective = hover + kp * (target - altitude) - kd * climb_rate
    if not math.isfinite(collective):
        collective = hover
    return min(ceiling, max(0.0, collective))


@dataclass(frozen=True)
class RotorSet:
    """
    Rotors as PX4's ``CA_ROTORi_*`` describe them (FRD, axis -z), or the vehicle's true ones.

    Attributes
    ----------
    px, py : tuple of n float
        Positions (m; PX4's airframe files may give any common scale).
    km : tuple of n float
        Drag moment / thrust (N m per N); its sign is the spin direction.
    ct : tuple of n float
        Thrust per unit actuator (N).

    """

    px: tuple
    py: tuple
    km: tuple
    ct: tuple

    def __post_init__(self):
        n = len(self.px)
        for name in ('py', 'km', 'ct'):
            values = getattr(self, name)
            if len(values) != n or not all(math.isfinite(v) for v in values):
                raise ParameterError(f'{name}: expected {n} finite values, got {list(values)}')
        if n < 4 or not all(c > 0.0 for c in self.ct):
            raise ParameterError(f'ct: expected >= 4 positive thrust coefficients, got '
                                 f'{list(self.ct)}')

    def effectiveness(self):
        """Return E (6, n): moment rows (roll, pitch, yaw; N m) over thrust rows (N), FRD."""
        axis = np.array([0.0, 0.0, -1.0])
        cols = []
        for x, y, km, ct in zip(self.px, self.py, self.km, self.ct):
            moment = ct * np.cross([x, y, 0.0], axis) - ct * km * axis
            cols.append(np.concatenate([moment, ct * axis]))
        return np.array(cols).T


# PX4's SIH quadrotor X: 10040_sihsim_quadx's CA_ROTORi_* (CT at its default 6.5) ...
SIH_QUADX_ALLOCATION = RotorSet(px=(1.0, -1.0, 1.0, -1.0), py=(1.0, -1.0, -1.0, 1.0),
                                km=(0.05, 0.05, -0.05, -0.05), ct=(6.5,) * 4)
# ... and the vehicle SIH simulates (sih.cpp: SIH_L_ROLL = SIH_L_PITCH 0.2 m, SIH_T_MAX 5 N,
# SIH_Q_MAX 0.1 N m per rotor, linear in the actuator signal).
SIH_QUADX_VEHICLE = RotorSet(px=(0.2, -0.2, 0.2, -0.2), py=(0.2, -0.2, -0.2, 0.2),
                             km=(0.02, 0.02, -0.02, -0.02), ct=(5.0,) * 4)


def normalized_mix(allocation):
    """
    Return PX4's normalized mix (n, 6): ``geninv(E)`` with its torque columns scaled.

    As ``ControlAllocationPseudoInverse::updateControlAllocationMatrixScale`` and
    ``normalizeControlAllocationMatrix`` (``_normalize_rpy`` true, as for multicopters).
    """
    mix = np.linalg.pinv(allocation.effectiveness())
    n = mix.shape[0]
    roll_n = int(np.sum(np.abs(mix[:, 0]) > 1e-3))
    pitch_n = int(np.sum(np.abs(mix[:, 1]) > 1e-3))
    roll = math.sqrt(np.sum(mix[:, 0] ** 2) / (roll_n / 2.0)) if roll_n else 1.0
    pitch = math.sqrt(np.sum(mix[:, 1] ** 2) / (pitch_n / 2.0)) if pitch_n else 1.0
    scale = np.ones(6)
    scale[0] = scale[1] = max(roll, pitch)
    scale[2] = float(np.max(mix[:, 2]))
    for axis in (2, 1, 0):  # thrust: the mean |entry| of the non-zero ones
        col = np.abs(mix[:, 3 + axis])
        nz = int(np.sum(col > np.finfo(np.float32).eps))
        scale[3 + axis] = float(np.sum(col)) / nz if nz else scale[5]
    out = mix / np.where(scale > np.finfo(np.float32).eps, scale, 1.0)
    out[np.abs(out) < 1e-3] = 0.0
    assert out.shape == (n, 6)
    return out


class TorqueNormalizer:
    """
    Turn a body moment (N m, FRD) into the normalized torque PX4's allocator will make it.

    Parameters
    ----------
    allocation : RotorSet
        What PX4 is configured with (its ``CA_ROTORi_*``).
    vehicle : RotorSet
        The true rotors: positions (m), thrust (N) and drag moment per unit actuator.

    """

    def __init__(self, allocation=SIH_QUADX_ALLOCATION, vehicle=SIH_QUADX_VEHICLE):
        if len(allocation.px) != len(vehicle.px):
            raise ParameterError(f'rotors: PX4 has {len(allocation.px)}, the vehicle '
                                 f'{len(vehicle.px)}')
        self.mix = normalized_mix(allocation)
        e = vehicle.effectiveness()[:3]
        self._a = e @ self.mix[:, :3]        # moment per unit normalized torque (N m)
        self._b = e @ self.mix[:, 3:]        # moment per unit normalized thrust
        if np.linalg.cond(self._a) > 1e6:
            raise ParameterError('rotors: the vehicle cannot make every moment PX4 allocates '
                                 f'(condition number {np.linalg.cond(self._a):.3g})')
        self._a_inv = np.linalg.inv(self._a)

    @property
    def full_scale(self):
        """Give the moment (N m, FRD) of a normalized torque of 1 on each axis alone."""
        return tuple(float(v) for v in np.diag(self._a))

    def normalize(self, moment_frd, thrust_frd=(0.0, 0.0, 0.0)):
        """Return the normalized torque (3,) for a moment (N m, FRD) at a normalized thrust."""
        rhs = np.asarray(moment_frd, float) - self._b @ np.asarray(thrust_frd, float)
        return tuple(float(v) for v in self._a_inv @ rhs)

    def moment(self, torque_n, thrust_frd=(0.0, 0.0, 0.0)):
        """Give what the vehicle makes of a normalized torque: N m, FRD, at a normalized thrust."""
        return tuple(float(v) for v in self._a @ np.asarray(torque_n, float)
                     + self._b @ np.asarray(thrust_frd, float))


def _lowest_line(bins):
    """
    Return ``(x1, o1, slope)``: the line through two lowest bounds of ``bins``.

    Those of the first and of the last third of ``bins`` (at least three
    ``[x, offset, bin]``; a third holds at least one).
    """
    third = max(1, len(bins) // 3)
    (x1, o1, _), (x2, o2, _) = (min(part, key=lambda p: p[1])
                                for part in (bins[:third], bins[-third:]))
    return x1, o1, (o2 - o1) / (x2 - x1)


class ClockMap:
    """
    Map PX4's timestamps (µs since its boot) onto the local clock (ns), its rate included.

    Each sample gives an upper bound on the offset, ``received - sampled`` (the
    crossing's delay on top): the samples that crossed fastest bound it best.
    PX4's clock may run at another rate than ours. The rate is the line through
    the lowest bound of the first and of the last third of up to
    :data:`HISTORY` quarter seconds (8 s), each kept as its lowest bound, once
    they span :data:`MIN_SKEW_SPAN` (a shorter span read a load burst's slower
    crossings as a rate: 0.4%, 4 ms of drift in a second, on a loaded machine).
    The offset is the lowest bound over the last ``window`` samples, taken along
    that rate; a mapped stamp is late by about the fastest crossing (about 1 ms
    for PX4's 100 Hz odometry over uXRCE-DDS).

    Two jumps start the estimate afresh: PX4's clock going back by more than
    ``reset`` s (a reboot), and a crossing faster than the line by more than
    :data:`JUMP_NS` (PX4's clock leaping forward). SITL's SIH does the second on a
    loaded machine: its clock ran at 0.94-0.99 of ours, fell 0.3-0.37 s behind and
    caught up at once, every 10-20 s; a minute's rate across such leaps stamped its
    odometry 100-370 ms old. After a leap the rate fitted before it is kept until
    the new history spans :data:`MIN_SKEW_SPAN`. Between leaps SIH's rate wandered
    from 0.87 to 0.99 second by second: when the lowest bounds stray from their line
    by more than :data:`UNSTEADY_NS`, the offset comes from the newest quarter second
    along the rate of the newest 1.5 s (a wandering clock cannot be told from slower
    crossings over longer spans; a steady one keeps the long, load-proof fit).
    """

    MIN_SKEW_SPAN = 2.0   # s of history before a rate is fitted
    MAX_SKEW = 50.0       # ns per us: 5% (a PX4 clock off by more is a broken one)
    BIN_US = 250_000      # the history keeps the lowest bound of each quarter second
    HISTORY = 32          # quarter seconds: 8 s
    JUMP_NS = 30_000_000  # a crossing 30 ms faster than the line: PX4's clock leapt forward
    UNSTEADY_NS = 10_000_000  # lowest bounds 10 ms off their line: a wandering clock
    SHORT = 25            # samples (0.25 s at 100 Hz) for the offset of a wandering clock
    SHORT_BINS = 6        # quarter seconds for its rate

    def __init__(self, window=200, reset=1.0):
        self._samples = deque(maxlen=int(window))
        self._bins = deque(maxlen=self.HISTORY)  # [x, offset, bin]
        self._last_us = None
        self.reset_s = float(reset)
        self.resets = 0
        self._line = None
        self._prior = 0.0     # the rate used while the history is short
        self._skew_now = 0.0  # refitted when the history gains a quarter second
        self._unsteady = False

    def observe(self, sample_us, received_ns):
        """Take one sample's PX4 stamp (µs) and the local time it arrived (ns)."""
        sample_us = int(sample_us)
        offset = int(received_ns) - sample_us * 1000
        if self._last_us is not None and sample_us < self._last_us - self.reset_s * 1e6:
            self._restart(0.0)  # a reboot: nothing of the old clock holds
        elif self._samples and offset < self._predicted(sample_us) - self.JUMP_NS:
            self._restart(self._skew_now)  # a leap forward: the rate still holds
        self._last_us = sample_us
        self._samples.append((sample_us, offset))
        b = sample_us // self.BIN_US
        if self._bins and self._bins[-1][2] == b:
            if offset < self._bins[-1][1]:
                self._bins[-1][:2] = [sample_us, offset]
        else:
            self._bins.append([sample_us, offset, b])
            self._skew_now = self._skew()
        self._line = None

    def _restart(self, prior):
        self._samples.clear()
        self._bins.clear()
        self._skew_now = self._prior = prior
        self._line, self._unsteady = None, False
        self.resets += 1

    def _predicted(self, sample_us):
        """Return the offset (ns) the current line gives at ``sample_us``."""
        if self._line is None:
            self._line = self._fit()
        x, o, skew = self._line
        return o + skew * (sample_us - x)

    def _skew(self):
        """
        Return PX4's rate against ours (ns of offset per µs); the prior on a short history.

        Also decide whether the clock is steady: a bin's lowest bound further than
        :data:`UNSTEADY_NS` from the line means a clock whose rate wanders (SITL), whose
        offset then comes from the newest :data:`SHORT` samples along the rate of the
        newest :data:`SHORT_BINS` quarter seconds.
        """
        bins = list(self._bins)
        self._unsteady = len(bins) >= 3 and self._wanders(bins)
        if self._unsteady:
            bins = bins[-self.SHORT_BINS:]
        if len(bins) < 6 or bins[-1][0] - bins[0][0] < self.MIN_SKEW_SPAN * 1e6 and \
                not self._unsteady:
            return self._prior
        skew = _lowest_line(bins)[2]
        return max(-self.MAX_SKEW, min(self.MAX_SKEW, skew))

    def _wanders(self, bins):
        """Tell whether the lowest bounds stray from their line by more than UNSTEADY_NS."""
        x1, o1, skew = _lowest_line(bins)
        return any(abs(o - o1 - skew * (x - x1)) > self.UNSTEADY_NS for x, o, _ in bins)

    def _fit(self):
        """Return ``(x, offset, skew)``: the line's anchor (the newest sample) and slope."""
        skew = self._skew_now
        x_ref = self._samples[-1][0]
        samples = list(self._samples)[-self.SHORT:] if self._unsteady else self._samples
        if skew == 0.0:
            return x_ref, min(o for _, o in samples), 0.0
        return x_ref, min(o - skew * (x - x_ref) for x, o in samples), skew

    def to_local_ns(self, sample_us):
        """Return the local stamp (ns) of a PX4 stamp (µs); None before any sample."""
        if not self._samples:
            return None
        if self._line is None:
            self._line = self._fit()
        x, o, skew = self._line
        return int(sample_us) * 1000 + int(round(o + skew * (int(sample_us) - x)))


__all__ = ['ClockMap', 'RotorSet', 'SIH_QUADX_ALLOCATION', 'SIH_QUADX_VEHICLE',
           'TorqueNormalizer', 'altitude_hold', 'attitude_setpoint', 'enu_flu_to_ned_frd',
           'frd_flu', 'ned_frd_to_enu_flu', 'normalized_mix']
