"""
``dtdo identify`` and ``dtdo tune`` on a bag: the flight in, physics and checked gains out.

:func:`read_flight` takes what :func:`~dtdo_attitude.analysis.sysid.identify` needs
from a bag recorded by the recorder (any plant behind ``imu`` and
``torque_command``): the Imu's stamps and body rates, the torque commands with
their stamps, and the identification signal (``dtdo_controller/sysid_excitation``)
where it was recorded. :func:`airframe_text` writes the physics as an airframe
file; :func:`tune` designs the gains from it and checks them before they fly.
"""

import math
from dataclasses import dataclass

import numpy as np

from ..analysis.sysid import AXES, LinearActuator, RotorActuator, identify
from ..core.exceptions import IdentificationError
from .analyze import load, node_parameters, _name

FLIGHT_ROLES = ('imu', 'torque', 'sysid', 'reference', 'attitude', 'error', 'parameters')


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

    events = node_parameters(run.series('parameters'), _name(namespace, '/dtdo_controller'))
    from .replay import _options
    cmd_t, transport, clock = _command_times(torque, seconds)
    return Flight(seconds(imu.stamp_ns), w, cmd_t, torque.values,
                  series('sysid'), run.controller_values(), _options(events),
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


def _with_transport(result, flight):
    """Return ``result`` with the stamp-to-arrival transport added to the input delay."""
    from dataclasses import replace

    d = flight.transport
    extra = {**result.extra, 'command_time': flight.command_time,
             'transport_median': d, 'delay_after_arrival': result.input_delay}
    return replace(result, input_delay=result.input_delay + d,
                   input_delay_ci=tuple(v + d for v in result.input_delay_ci), extra=extra)


def actuator_of(values):
    """
    Return how the bag's commands become moments: its rotors where the controller knew them.

    A controller flown with an airframe's rotors (``rotor.k_f`` > 0: mass, geometry, arm,
    ``k_f``, ``k_m`` and speed limits) gives a :class:`RotorActuator` with its mixer;
    else the torque itself lags (:class:`LinearActuator`).
    """
    if values.get('rotor.k_f', 0.0) <= 0.0:
        return LinearActuator()
    from ..params.scenario import from_values, load_values
    from ..sim import build

    base = load_values('airframe')
    base.update({k: v for k, v in values.items() if k in base or '.' in k})
    base.update({'plant': 'rigid_body', 'fault.type': 'none', 'disturbance.enabled': False})
    return RotorActuator(build.plant(from_values(base, 'identify')))


def identify_bag(path, namespace=''):
    """Identify the vehicle of a bag; return ``(Identification, Flight)``."""
    flight = read_flight(path, namespace)
    actuator = actuator_of(flight.values)
    try:
        result = identify(flight.imu_t, flight.imu_w, flight.cmd_t, flight.cmd_u,
                          flight.excitation, actuator=actuator)
    except IdentificationError as exc:
        hint = '' if flight.excitation is not None else (
            ' (the bag has no dtdo_controller/sysid_excitation: fly with sysid.amplitude > 0)')
        raise IdentificationError(f'{path}: {exc}{hint}') from None
    result = _with_transport(result, flight)
    result.extra['actuator'] = ('rotors (the airframe\'s mixer, thrust k_f w^2, each rotor '
                                'speed lagging)' if isinstance(actuator, RotorActuator)
                                else 'torque lag (no rotors known)')
    if flight.excitation is None:
        result.extra['note'] = ('no dtdo_controller/sysid_excitation in the bag: the whole '
                                'flight is fitted')
    return result, flight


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


def _corners(result, model):
    """Yield (inertia scale, motor time constant, unknown delay in T0) at the box's corners."""
    ratios = [result.inertia_ci[i] / result.inertia[i] for i in range(3) if result.identified[i]]
    low = min(r[0] for r in ratios)
    high = max(r[1] for r in ratios)
    extra = max(0.0, result.input_delay_ci[1] - result.input_delay) / model.sample_period
    for scale in (low, high):
        for tau in result.motor_time_constant_ci:
            for delay in (0.0, extra):
                yield float(scale), float(tau), float(delay)


def tune(result, flight):
    """Design gains from the identified physics and check them; return a :class:`TuneCheck`."""
    from ..analysis.stability import analyze, delay_margin
    from ..params.scenario import build_core

    values = {**physics(result, flight.values), 'gains': 'auto'}
    model, gains = build_core(values)
    corners = list(_corners(result, model))
    radius = max(analyze(model, gains, 'zoh', d, s, tau).spectral_radius
                 for s, tau, d in corners)
    margin = delay_margin(model, gains) * model.sample_period
    reason = ''
    if not radius < 1.0:
        reason = (f'the design is unstable somewhere in the identified intervals (spectral '
                  f'radius {radius:.4f} >= 1); fly a longer or larger excitation')
    predicted = replayed = recorded = None
    if flight.reference is not None and values.get('rotor.k_f', 0.0) > 0.0:
        predicted = _replay(values, flight, result)
        flown = flight.values  # its model and gains; the plant the identified one
        ids = [i for i in range(3) if result.identified[i]]
        keys = [('model.ixx', 'model.iyy', 'model.izz')[i] for i in ids]
        scale = float(np.mean([result.inertia[i] / flown[k] for i, k in zip(ids, keys)]))
        replayed = _replay({**flown, 'plant.inertia_scale': scale,
                            'rotor.time_constant_scale': result.motor_time_constant /
                            max(flown['model.motor_time_constant'], 1e-6)}, flight, result)
        recorded = _recorded_rms(flight)
        if not reason and not np.all(np.isfinite(predicted)):
            reason = 'the recorded flight, flown through the identified model, diverged'
        elif not reason and replayed is not None and np.all(np.isfinite(replayed)) and \
                np.max(predicted) > 2.0 * max(np.max(replayed), 1e-4):
            reason = (f'the new gains track the recorded reference worse than the flown ones '
                      f'(RMS {np.max(predicted):.3g} against {np.max(replayed):.3g} rad)')
    return TuneCheck(gains, float(radius), len(corners), float(margin), predicted, replayed,
                     recorded, not reason, reason)


class _Recorded:
    """The bag's reference, sampled as a reference trajectory (linear between samples)."""

    def __init__(self, t, values):
        self.t, self.v = t, values

    def sample(self, t):
        a = tuple(float(np.interp(t, self.t, self.v[:, j])) for j in range(3))
        return a, (0.0, 0.0, 0.0)


def _replay(values, flight, result):
    """
    Fly the recorded reference through a rigid body; return the true tracking RMS.

    ``values`` are the controller's (model and gains) with the plant's mismatch
    (``plant.inertia_scale``, ``rotor.time_constant_scale``); the Imu at the flight's
    rate, the torque acting the identified delay after its tick.
    """
    from ..bench.liveloop import fly
    from ..live.control_loop import LoopOptions
    from ..params.scenario import from_values, load_values
    from ..sim.sensor import TimingSpec

    base = load_values('airframe')
    base.update({k: v for k, v in values.items() if k in base or '.' in k})
    t_ref, ref = flight.reference
    t_end = float(min(t_ref[-1], flight.cmd_t[-1]))
    base.update({'plant': 'rigid_body', 'fault.type': 'none', 'duration': t_end,
                 'disturbance.enabled': False})
    scenario = from_values(base, 'replay')
    rate = max(1.0, min(1000.0, result.imu_rate))
    res = fly(scenario, TimingSpec(rate=rate), LoopOptions.from_values(flight.options),
              transport=result.input_delay, reference=_Recorded(t_ref, ref))
    if res.diverged:
        return np.full(3, math.inf)
    return res.rms_after(1.0)


def _recorded_rms(flight):
    """Return the bag's tracking RMS from 1 s on: the plant's truth if recorded, else the error."""
    if flight.truth is not None and flight.reference is not None:
        t, att = flight.truth
        tr, ref = flight.reference
        keep = (t >= 1.0) & (t <= tr[-1])
        e = att[keep] - np.column_stack([np.interp(t[keep], tr, ref[:, j]) for j in range(3)])
        e = e - 2.0 * np.pi * np.round(e / (2.0 * np.pi))
        return np.sqrt(np.mean(e * e, axis=0))
    if flight.tracking is not None:
        t, e = flight.tracking
        e = e[t >= 1.0]
        return np.sqrt(np.mean(e * e, axis=0))
    return None


__all__ = ['Flight', 'TuneCheck', 'airframe_text', 'identify_bag', 'physics', 'read_flight',
           'tune']
