"""
A bag for identification: the flight in, an airframe file out.

:func:`read_flight` takes what :func:`~dtdo_attitude.analysis.sysid.identify` needs
from a bag recorded by the recorder (any plant behind ``imu`` and
``torque_command``): the Imu's stamps and body rates, the torque commands with
their arrival (or, where the plant reports them, the instants they started to
act: ``quad_plant_sim/applied_torque``), and the identification signal
(``dtdo_controller/sysid_excitation``) where it was recorded. :func:`airframe_text`
writes the identified physics (and a :class:`TuneCheck`'s figures) as an airframe
file. ``dtdo identify`` and ``dtdo tune`` run them through
:mod:`dtdo_attitude.bench.identify`.
"""

from dataclasses import dataclass

import numpy as np

from ..analysis.sysid import AXES
from .analyze import declared_parameters, load, _name

FLIGHT_ROLES = ('imu', 'torque', 'applied', 'sysid', 'reference', 'attitude', 'error',
                'parameters')


@dataclass(frozen=True)
class Flight:
    """One bag's series for identification (times in s from the first torque command)."""

    imu_t: np.ndarray
    imu_w: np.ndarray
    cmd_t: np.ndarray
    cmd_u: np.ndarray
    excitation: tuple
    values: dict
    options: dict
    reference: tuple
    truth: tuple
    tracking: tuple
    t0_ns: int
    transport: float = 0.0
    command_time: str = 'stamp'


def read_flight(path, namespace=''):
    """Return the :class:`Flight` of a bag, or raise BagError naming what it lacks."""
    run = load(path, namespace, FLIGHT_ROLES, required=('imu', 'torque'))
    imu, torque = run.series('imu'), run.series('torque')
    t0 = int(torque.stamp_ns.min())
    w = np.array([(m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z)
                  for m in imu.raw], float).reshape(-1, 3)

    def seconds(ns):
        return (np.asarray(ns, dtype=np.int64) - t0) * 1e-9

    def series(key):
        s = run.series(key)
        return None if s is None or not len(s.stamp_ns) else (seconds(s.stamp_ns), s.values)

    start = declared_parameters(run.series('parameters'), _name(namespace, '/dtdo_controller'))
    from .replay import _options
    applied = run.series('applied')
    if applied is not None and len(applied.stamp_ns) >= len(torque.stamp_ns) // 2:
        cmd_t, transport, clock = _applied_times(torque, applied, seconds)
        torque = applied
    else:
        cmd_t, transport, clock = _command_times(torque, seconds)
    return Flight(seconds(imu.stamp_ns), w, cmd_t, torque.values,
                  series('sysid'), run.controller_values(), _options(start),
                  series('reference'), series('attitude'), series('error'), t0, transport,
                  clock)


MAX_TRANSPORT = 0.1  # s: a recorder's receive time later than this is another clock


def _command_times(torque, seconds):
    """
    Return when each command started to act as far as the bag knows, and the transport.

    A command acts when it arrives, not at its stamp: over DDS its transport varies
    by milliseconds (1.1 to 5.7 ms, p5 to p99, on two busy cores), and an integrated
    rate accumulates that. The recorder's receive time (the bag's log time, taken on
    the same host as the vehicle's link) is the arrival; the fit's delay is then
    what comes after it, and the median transport (stamp to arrival) is added back
    for the controller's ``model.input_delay``. A recorder on another clock (log
    times before the stamps, or later than :data:`MAX_TRANSPORT`) falls back to the
    stamps.
    """
    lag = (torque.log_ns.astype(np.int64) - torque.stamp_ns.astype(np.int64)) * 1e-9
    median = float(np.median(lag)) if len(lag) else -1.0
    if 0.0 <= median <= MAX_TRANSPORT and np.percentile(lag, 1) >= -1e-3:
        return seconds(torque.log_ns), median, 'arrival'
    return seconds(torque.stamp_ns), 0.0, 'stamp'


def _applied_times(torque, applied, seconds):
    """
    Return when each command started to act as the plant reports it, and the transport.

    The plant's ``applied_torque`` is stamped with the instant each command began
    to act on it: no transport jitter, no executor's turn (a Python plant on two
    busy cores took a command up to 11 ms after it reached the recorder at p95,
    24 ms at p99, and the fit read the difference as motor lag). The transport is
    the median of each application less the stamp of the command before it.
    """
    sent = np.sort(torque.stamp_ns.astype(np.int64))
    at = applied.stamp_ns.astype(np.int64)
    before = np.searchsorted(sent, at, side='right') - 1
    ok = before >= 0
    lag = (at[ok] - sent[before[ok]]) * 1e-9
    return seconds(at), float(np.median(lag)) if len(lag) else 0.0, 'applied'


def with_transport(result, flight):
    """Return ``result`` with the stamp-to-arrival transport added to the input delay."""
    from dataclasses import replace

    d = flight.transport
    extra = {**result.extra, 'command_time': flight.command_time,
             'transport_median': d, 'delay_after_arrival': result.input_delay}
    return replace(result, input_delay=result.input_delay + d,
                   input_delay_ci=tuple(v + d for v in result.input_delay_ci), extra=extra)


def physics(result, values):
    """Return ``values`` with the identified inertia, motor time constant and delay."""
    out = dict(values)
    for i, key in enumerate(('model.ixx', 'model.iyy', 'model.izz')):
        if result.identified[i]:
            out[key] = float(result.inertia[i])
    out['model.motor_time_constant'] = float(result.motor_time_constant)
    out['model.input_delay'] = float(result.input_delay)
    return out


def _fmt(v):
    return f'{v:.6g}'


def airframe_text(result, values, source, check=None):
    """
    Return an airframe file (``/**: ros__parameters:``) with the identified physics.

    The inertia, motor time constant and input delay are identified; the rest
    (arm, mass, rotors) is what the bag's controller flew with. With ``check``
    (a :class:`TuneCheck`), the design and its check's figures are added.
    """
    v = physics(result, values)
    lines = [f'# Identified by dtdo identify from {source}.']
    for i, axis in enumerate(AXES):
        key = ('ixx', 'iyy', 'izz')[i]
        if result.identified[i]:
            lo, hi = result.inertia_ci[i]
            lines.append(f'#   {key} {_fmt(result.inertia[i])} kg m^2, 95% [{_fmt(lo)}, '
                         f'{_fmt(hi)}]')
        else:
            lines.append(f'#   {key}: not identified ({result.notes[i]}); the flown value kept')
    lo, hi = result.motor_time_constant_ci
    lines.append(f'#   motor_time_constant {_fmt(result.motor_time_constant)} s, 95% '
                 f'[{_fmt(lo)}, {_fmt(hi)}]')
    lo, hi = result.input_delay_ci
    lines.append(f'#   input_delay {_fmt(result.input_delay)} s, 95% [{_fmt(lo)}, {_fmt(hi)}]'
                 ' (tick stamp to the torque acting: transport and actuator latency)')
    if check is not None:
        lines += [f'# {line}' for line in check.summary().splitlines()]
    lines += ['/**:', '  ros__parameters:']
    lines.append(f'    sample_period: {_fmt(v["sample_period"])}')
    if v.get('rotor.k_f', 0.0) > 0.0:
        lines.append('    plant: rigid_body')
    lines.append('    model: {' + ', '.join(
        f'{k}: {_fmt(v["model." + k])}' for k in ('arm_length', 'ixx', 'iyy', 'izz',
                                                  'drag_coefficient', 'motor_time_constant',
                                                  'input_delay')) + '}')
    if v.get('rotor.k_f', 0.0) > 0.0:
        lines.append(f'    airframe: {{mass: {_fmt(v["airframe.mass"])}, '
                     f'geometry: {v["airframe.geometry"]}}}')
        lines.append('    rotor: {' + ', '.join(f'{k}: {_fmt(v["rotor." + k])}' for k in
                                                ('k_f', 'k_m', 'w_min', 'w_max')) + '}')
    if check is not None:
        g = check.gains
        lines.append('    gains: auto  # the design below, for reference (dtdo design)')
        lines.append(f'    # a1: {list(g.a1)}, zeta: {list(g.zeta)}, lag_compensation: '
                     f'{g.lag_compensation}, observer.bandwidth: {g.observer_bandwidth}')
    return '\n'.join(lines) + '\n'


@dataclass(frozen=True)
class TuneCheck:
    """
    The check of gains designed from identified physics, before they fly.

    Attributes
    ----------
    radius : float
        Largest closed-loop spectral radius over the corners of the identified
        intervals (inertia, motor time constant, a delay up to the interval's top).
    corners : int
        Plants checked.
    delay_margin : float
        Extra input delay (s) the design tolerates on the identified model.
    predicted_rms, replayed_rms, recorded_rms : ndarray (3,) or None
        Tracking RMS (rad) of the recorded reference flown through the identified
        model with the new gains, with the gains the bag flew, and recorded in the bag.
    passed : bool
    reason : str
        Why it failed ('' when it passed).

    """

    gains: object
    radius: float
    corners: int
    delay_margin: float
    predicted_rms: np.ndarray
    replayed_rms: np.ndarray
    recorded_rms: np.ndarray
    passed: bool
    reason: str

    def summary(self):
        """Return the check's figures, one per line."""
        def v(a):
            return 'n/a' if a is None else '[' + ', '.join(f'{x:.3g}' for x in a) + ']'
        return '\n'.join([
            f'check: {"passed" if self.passed else "FAILED: " + self.reason}',
            f'  spectral radius <= {self.radius:.4f} over {self.corners} plants at the '
            'corners of the identified intervals',
            f'  delay margin {1e3 * self.delay_margin:.2f} ms beyond the identified delay',
            f'  recorded flight, tracking RMS (rad): recorded {v(self.recorded_rms)}, '
            f'replayed through the identified model {v(self.replayed_rms)}, '
            f'with the new gains {v(self.predicted_rms)}'])

    def as_json(self):
        """Return the check as a JSON mapping."""
        def v(a):
            return None if a is None else [float(x) for x in a]
        return {'passed': self.passed, 'reason': self.reason, 'spectral_radius': self.radius,
                'corners': self.corners, 'delay_margin': self.delay_margin,
                'predicted_rms': v(self.predicted_rms), 'replayed_rms': v(self.replayed_rms),
                'recorded_rms': v(self.recorded_rms)}


__all__ = ['Flight', 'TuneCheck', 'airframe_text', 'physics', 'read_flight', 'with_transport']
