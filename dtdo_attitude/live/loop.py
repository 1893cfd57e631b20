"""
ROS-free pieces of the live control loop, so the nodes only convert messages.

- :class:`ImuGate` checks Imu samples, averages a tick's worth into one
  :class:`Measurement` and extracts continuous Euler angles.
- :class:`ReferenceBuffer` turns a stamped reference stream into the preview
  X1d(k), X1d(k+1), X1d(k+2) the law needs.
- :class:`TickMonitor` measures timer periods and missed ticks.
- :func:`check_change` validates a parameter change with the stability analysis.

The tick itself, which decides what flies, is :class:`~.control_loop.ControlLoop`.
- :class:`Lockstep` is the plant's side of ``use_sim_time``; :func:`command_segments`
  splits a real-time plant's interval at the commands that arrived in it.
"""

import math
from collections import Counter, deque
from dataclasses import dataclass, replace

import numpy as np

from ..core.euler import (body_to_euler_rates, euler_nearest, euler_rates_to_body,
                          quaternion_from_euler)
from ..core.exceptions import DtdoError
from ..params.table import CONTROLLER_PARAMETERS
from ..params.scenario import build_core, model_of
from ..analysis.stability import analyze
from ..core.types import ZERO3, ReferencePreview


def off_clock(stamp_ns, now_ns, tolerance_ns):
    """
    Return why ``stamp_ns`` is further than ``tolerance_ns`` from ``now_ns``, or None.

    ``stamp_in_future`` or ``stamp_too_old`` (another clock, a stale or a future
    stamp); None within the tolerance, or with no check (a tolerance of 0).
    """
    if not tolerance_ns or now_ns is None:
        return None
    off = int(stamp_ns) - int(now_ns)
    if off > tolerance_ns:
        return 'stamp_in_future'
    if off < -tolerance_ns:
        return 'stamp_too_old'
    return None


@dataclass(frozen=True)
class Measurement:
    """
    What the Imu samples of one tick measured: their mean, continuous in Euler angles.

    Attributes
    ----------
    stamp_ns : int
        The samples' mean stamp, the instant the mean stands for.
    attitude, rates : tuple of float
        ZYX Euler angles (rad) and their rates (rad/s) at ``stamp_ns``.
    quaternion, body_rates : tuple of float
        The newest sample's unit quaternion (x, y, z, w) and body rates (rad/s).
    newest_ns : int
        The newest sample's stamp.
    count : int
        Samples averaged.
    spread : float
        Variance of their stamps (s²): the mean attitude of a vehicle that
        accelerates by a is off by a·spread/2, which the loop takes out.

    """

    stamp_ns: int
    attitude: tuple
    rates: tuple
    quaternion: tuple
    body_rates: tuple
    newest_ns: int
    count: int = 1
    spread: float = 0.0


class ImuGate:
    """
    Validate Imu samples, average a tick's worth, and track a continuous ZYX attitude.

    :meth:`check` refuses a bad sample and counts why; :meth:`measure` turns the
    samples one tick accepted into one :class:`Measurement`: their mean body
    rate and sign-aligned mean quaternion at their mean stamp (PX4 integrates
    its gyro between controller updates the same way), the Euler angles taken
    nearest a prediction so that a pitch past ±π/2 stays continuous.

    Parameters
    ----------
    max_rate : float
        Body rates beyond this (rad/s) are clipped to it and counted
        (``rate_clipped``): a vehicle that spins faster than the limit keeps
        being flown, and recovers, instead of being dropped for good.
    implausible_factor : float
        Rates beyond ``implausible_factor * max_rate`` mean a broken sensor:
        the sample is dropped (``rate_implausible``).
    stamp_tolerance : float
        Samples stamped further than this (s) from the controller's clock are
        dropped (``stamp_in_future``, ``stamp_too_old``); 0 disables the check.

    """

    def __init__(self, max_rate=50.0, implausible_factor=10.0, stamp_tolerance=0.0):
        self.max_rate = float(max_rate)
        self.implausible = float(implausible_factor) * self.max_rate
        self.stamp_tolerance_ns = int(float(stamp_tolerance) * 1e9)
        self.dropped = Counter()
        self._dropped_at_accept = {}
        self.clipped = 0
        self.accepted = 0
        self.stamp = None
        self.reset()

    def refusals(self):
        """Return ``{cause: count}`` of the samples dropped since the last accepted one."""
        before = self._dropped_at_accept
        return {k: n - before.get(k, 0) for k, n in self.dropped.items()
                if n > before.get(k, 0)}

    def reset(self):
        """Forget the attitude history (the next measurement picks the principal solution)."""
        self.last = None  # the newest Measurement

    def check(self, quaternion, rates, stamp_ns, now_ns=None):
        """
        Return ``(stamp, unit quaternion, body rates)`` of a good sample, or None (counted).

        ``quaternion`` is (x, y, z, w); ``rates`` body rates (rad/s); ``stamp_ns``
        the header stamp and ``now_ns`` the controller's clock, integer ns. A
        sample not newer than the last accepted one is refused
        (``stamp_out_of_order``, ``stamp_duplicate``), as is one stamped further than
        the stamp tolerance from the clock (``stamp_in_future``, ``stamp_too_old``).
        """
        values = (*quaternion, *rates)
        if not all(math.isfinite(v) for v in values):
            self.dropped['non_finite'] += 1
            return None
        norm = math.sqrt(sum(v * v for v in quaternion))
        if not 0.9 < norm < 1.1:
            self.dropped['bad_quaternion_norm'] += 1
            return None
        peak = max(abs(v) for v in rates)
        if peak > self.implausible:
            self.dropped['rate_implausible'] += 1
            return None
        cause = off_clock(stamp_ns, now_ns, self.stamp_tolerance_ns)
        if cause is not None:
            self.dropped[cause] += 1
            return None
        stamp_ns = int(stamp_ns)
        if self.stamp is not None and stamp_ns <= self.stamp:
            self.dropped['stamp_duplicate' if stamp_ns == self.stamp
                         else 'stamp_out_of_order'] += 1
            return None
        if peak > self.max_rate:
            self.clipped += 1
            lim = self.max_rate
            rates = tuple(min(max(v, -lim), lim) for v in rates)
        self.stamp = stamp_ns
        self.accepted += 1
        if self.dropped:
            self._dropped_at_accept = dict(self.dropped)
        return stamp_ns, tuple(v / norm for v in quaternion), tuple(float(v) for v in rates)

    def predict(self, stamp_ns):
        """Return the attitude at ``stamp_ns`` extrapolated from the last measurement (rad)."""
        last = self.last
        if last is None:
            return ZERO3
        dt = min(max((stamp_ns - last.stamp_ns) * 1e-9, 0.0), 0.1)
        return tuple(last.attitude[j] + dt * last.rates[j] for j in range(3))

    def measure(self, samples, prediction=None):
        """
        Return the :class:`Measurement` of ``samples`` (a non-empty list from :meth:`check`).

        The Euler angles are the solution nearest ``prediction`` (rad), by
        default :meth:`predict`'s.
        """
        n = len(samples)
        newest, q_new, w_new = samples[-1]
        if n == 1:
            stamp, q, w, spread = newest, q_new, w_new, 0.0
        else:
            first = samples[0][1]
            qs, ws, ts = [0.0] * 4, [0.0] * 3, []
            for t, qi, wi in samples:
                sign = 1.0 if sum(a * b for a, b in zip(qi, first)) >= 0.0 else -1.0
                for j in range(4):
                    qs[j] += sign * qi[j]
                for j in range(3):
                    ws[j] += wi[j]
                ts.append(t - newest)
            norm = math.sqrt(sum(v * v for v in qs))
            q = tuple(v / norm for v in qs)
            w = tuple(v / n for v in ws)
            mean = sum(ts) / n
            stamp = newest + int(round(mean))
            spread = sum((t - mean) ** 2 for t in ts) / n * 1e-18
        target = self.predict(stamp) if prediction is None else prediction
        attitude = euler_nearest(q, target)
        # sensor_msgs/Imu carries body rates; the law needs the rates of its Euler angles.
        self.last = Measurement(stamp, attitude, body_to_euler_rates(attitude, w), q_new,
                                w_new, newest, n, spread)
        return self.last

    def rebase(self, target):
        """
        Re-extract the last measurement as the solution nearest ``target`` (rad).

        After an outage the continuous angles may have wound up turns the vehicle
        made while nobody flew it; taken nearest the reference, the recovery goes
        the short way round instead of unwinding them.
        """
        last = self.last
        if last is None:
            return None
        q = last.quaternion if last.count == 1 else quaternion_from_euler(*last.attitude)
        attitude = euler_nearest(q, tuple(target))
        body = euler_rates_to_body(last.attitude, last.rates)
        self.last = replace(last, attitude=attitude, rates=body_to_euler_rates(attitude, body))
        return self.last


class ReferenceBuffer:
    """
    Stamped reference samples -> preview at arbitrary times.

    A quadratic through the last three samples (linear with two, hold with
    one) is evaluated at t, t + T0, t + 2 T0; its derivative gives the rates.
    Stamps are integer nanoseconds: times since the epoch in float seconds
    carry only ~0.2 µs of resolution, so every difference is taken in
    integers before it becomes a float.

    A sample further than ``jump`` (rad) from where the samples before it
    pointed (a step, a setpoint source that jumps, a reference resumed after
    a pause) starts the fit afresh from it (``discontinuities`` counts them):
    a quadratic through a 0.2 rad step, extrapolated 32 ms, asked the law for
    125 N m on the paper's vehicle. From a fresh start the law flies the step
    as a step. A smooth profile at 100 Hz misses its fit by micro-radians.
    """

    def __init__(self, max_angle=10.0, stamp_tolerance=0.0, horizon=3, jump=2e-3):
        self.max_angle = float(max_angle)
        self.stamp_tolerance_ns = int(float(stamp_tolerance) * 1e9)
        self.horizon = int(horizon)
        self.jump = float(jump)
        self.samples = deque(maxlen=3)
        self.dropped = Counter()
        self.discontinuities = 0

    def add(self, stamp_ns, angles, now_ns=None):
        """
        Add a sample stamped ``stamp_ns``; return False (and count why) if rejected.

        With a stamp tolerance, a sample stamped further than it from the
        controller's clock ``now_ns`` (a publisher on another clock, a stale or a
        future stamp) is refused: ``stamp_in_future`` or ``stamp_too_old``.
        """
        if not all(math.isfinite(v) for v in angles):
            self.dropped['non_finite'] += 1
            return False
        if max(abs(v) for v in angles) > self.max_angle:
            self.dropped['angle_out_of_range'] += 1
            return False
        cause = off_clock(stamp_ns, now_ns, self.stamp_tolerance_ns)
        if cause is not None:
            self.dropped[cause] += 1
            return False
        stamp_ns = int(stamp_ns)
        if self.samples and stamp_ns <= self.samples[-1][0]:
            if stamp_ns == self.samples[-1][0]:
                self.samples[-1] = (stamp_ns, tuple(angles))
                return True
            self.samples.clear()  # time went backwards (a restart): start over
        angles = tuple(float(v) for v in angles)
        if len(self.samples) >= 2:
            fit = self._fit((stamp_ns - self.samples[-1][0]) * 1e-9)[0]
            if max(abs(a - b) for a, b in zip(angles, fit)) > self.jump:
                self.samples.clear()
                self.discontinuities += 1
        self.samples.append((stamp_ns, angles))
        return True

    def _fit(self, tau):
        """Return the fit's ``(angles, rates)`` ``tau`` s after the newest sample (2+ samples)."""
        newest, y2 = self.samples[-1]
        t1 = (self.samples[-2][0] - newest) * 1e-9
        y1 = self.samples[-2][1]
        d1 = [(y2[j] - y1[j]) / -t1 for j in range(3)]  # slope of the newest interval
        if len(self.samples) == 2:
            return tuple(y2[j] + tau * d1[j] for j in range(3)), tuple(d1)
        # Newton form around the newest sample (at 0), quadratic through three samples.
        t0 = (self.samples[0][0] - newest) * 1e-9
        y0 = self.samples[0][1]
        c2 = [(d1[j] - (y1[j] - y0[j]) / (t1 - t0)) / -t0 for j in range(3)]
        return (tuple(y2[j] + tau * d1[j] + tau * (tau - t1) * c2[j] for j in range(3)),
                tuple(d1[j] + (2.0 * tau - t1) * c2[j] for j in range(3)))

    def preview(self, t_ns, period, ahead=0.0):
        """
        Return the :class:`ReferencePreview` at ``t_ns`` for period ``period`` (s).

        The preview's first point is never extrapolated further than ``ahead``
        (s) plus ``horizon`` periods past the newest sample (nor before the
        oldest), the next two one and two periods past it: a reference that stops
        or is stamped oddly holds its last trend for ``horizon`` periods, then
        that preview. ``ahead`` is how far past the tick the preview is asked for
        (the model's input delay: the law's reference is the one at the instant
        its command acts, as its state is); without it a reference stamped at
        the tick would reach the law that much late. Angles are clipped to
        ``max_angle``.
        """
        n = len(self.samples)
        if n == 0:
            return None
        if n == 1:
            a = self.samples[0][1]
            return ReferencePreview((a, a, a))
        newest = self.samples[-1][0]
        oldest = (self.samples[0][0] - newest) * 1e-9
        lead = ahead + self.horizon * period
        # Plain floats: this runs every tick, and numpy is slower on 3-vectors.
        # Each point clipped on its own horizon: the preview at t + T0 and t + 2 T0 of a
        # sample 12 ms old is exact, not bent onto the first point's limit.
        taus = [min(max((int(t_ns) - newest) * 1e-9 + period * i, oldest), lead + period * i)
                for i in range(3)]
        m = self.max_angle
        fits = [self._fit(tau) for tau in taus]
        return ReferencePreview(tuple(tuple(min(max(v, -m), m) for v in a) for a, _ in fits),
                                tuple(r for _, r in fits))


class TickMonitor:
    """
    Timer period statistics over the whole flight, and missed ticks (later than 1.5 periods).

    Periods are counted in 10 µs bins up to ten periods, with the longest one kept
    exactly (PX4's perf counters keep all-time figures the same way): a soak of an
    hour reports the percentiles of every tick at fixed memory, and a percentile
    costs one cumulative sum, not a sort of the last minute's samples. A
    percentile is the upper edge of its bin, so it is never reported low.
    """

    BIN = 1e-5  # s

    def __init__(self, period):
        self.period = float(period)
        self._bins = np.zeros(int(round(10.0 * self.period / self.BIN)) + 1, dtype=np.int64)
        self.longest = None
        self.missed = 0
        self.ticks = 0
        self._last = None

    def tick(self, now):
        """Record a tick at steady time ``now`` (s)."""
        self.ticks += 1
        if self._last is not None:
            dt = now - self._last
            self._bins[min(max(int(dt / self.BIN), 0), len(self._bins) - 1)] += 1
            if self.longest is None or dt > self.longest:
                self.longest = dt
            if dt > 1.5 * self.period:
                self.missed += int(round(dt / self.period)) - 1
        self._last = now

    @property
    def count(self):
        """Return how many periods have been recorded."""
        return self.ticks - 1 if self.ticks else 0

    def percentile(self, q):
        """Return a percentile ``q`` (0-100) of the recorded periods (s), or None."""
        if self.longest is None:
            return None
        cum = np.cumsum(self._bins)
        i = int(np.searchsorted(cum, q / 100.0 * cum[-1]))
        if i >= len(self._bins) - 1:  # the overflow bin: beyond ten periods
            return self.longest
        return min((i + 1) * self.BIN, self.longest)

    def percentiles(self):
        """Return (p50, p99, max) of the recorded periods (s), or Nones."""
        if self.longest is None:
            return None, None, None
        return self.percentile(50), self.percentile(99), self.longest


_SPECS = {p.name: p for p in CONTROLLER_PARAMETERS}


def check_change(current, changes, plant_sampling='zoh', delay_fraction=0.0,
                 inertia_ratio=(0.67, 1.5)):
    """
    Validate a parameter change; return ``(ok, reason, model, gains)``.

    ``current`` holds every controller parameter; ``changes`` the new values.
    The candidate must build (ranges) and be stable by the analysis, at the
    configured discretization on ``plant_sampling`` with the given delay, on
    the plant the candidate model describes, on the one the node believes in
    now (the current model's inertia and motor time constant), and on the
    ends of ``inertia_ratio`` (true / model inertia, the uncertainty the user
    allows). A model change that puts the vehicle in use outside that range
    (a 3x inertia "correction" in flight) is refused without analysis: linear
    stability there would rest on an unverified model, and the soak lost the
    vehicle in exactly that case (spectral radius 0.97, saturating commands).
    """
    values = dict(current)
    lo, hi = sorted(float(r) for r in inertia_ratio)
    try:
        for name, value in changes.items():
            values[name] = _SPECS[name].coerce(value)
        model, gains = build_core(values)
        now = model_of(current)
    except DtdoError as exc:
        return False, str(exc), None, None
    ratios = [getattr(now, k) / getattr(model, k) for k in ('ixx', 'iyy', 'izz')]
    outside = [(k, r) for k, r in zip(('ixx', 'iyy', 'izz'), ratios)
               if not lo * (1 - 1e-9) <= r <= hi * (1 + 1e-9)]
    if outside:
        k, r = outside[0]
        return (False, f'rejected: model.{k} {getattr(model, k):g} puts the vehicle in use '
                f'({getattr(now, k):g}) at x{r:.3g} of the new model, outside '
                f'stability_check.inertia_ratio [{lo:g}, {hi:g}]', None, None)
    plants = [(1.0, model.motor_time_constant, 'its own model')]
    if now != model:
        for scale in sorted({min(ratios), max(ratios)}):
            plants.append((scale, now.motor_time_constant,
                           f'the vehicle in use (inertia x{scale:.3g} of the new model, '
                           f'motor time constant {now.motor_time_constant:g} s)'))
    plants += [(r, model.motor_time_constant, f'inertia x{r:g} of the model '
                '(stability_check.inertia_ratio)') for r in (lo, hi) if r != 1.0]
    worst, where = -1.0, ''
    for scale, tau, label in plants:
        r = analyze(model, gains, plant_sampling, delay_fraction, scale,
                    plant_motor_time_constant=tau).spectral_radius
        if r > worst:
            worst, where = r, label
    if not worst < 1.0:
        return (False, f'rejected: spectral radius {worst:.3f} >= 1 on {where}, discretization '
                f'{gains.discretization}, {plant_sampling} plant, delay {delay_fraction:g} T0 '
                f'(a1={list(gains.a1)}, zeta={list(gains.zeta)}, motor time constant '
                f'{model.motor_time_constant:g} s)', None, None)
    return True, f'accepted: spectral radius {worst:.3f} (worst on {where})', model, gains


@dataclass
class Lockstep:
    """
    A simulator's clock that waits for the controller: the plant side of ``use_sim_time``.

    The plant advances simulated time by ``step_ns`` per physics step as fast as it can;
    at each control-period boundary it waits until a command stamped at (or after) that
    boundary arrives, so the controller, ticking on the published /clock, sees every
    period, however slow or loaded the machine. After ``timeout`` seconds (steady) of
    waiting it goes on without one and counts it: a controller that died does not stop
    the simulation, and the plant's command timeout applies in simulated time.
    """

    period_ns: int
    step_ns: int
    timeout: float = 0.5
    sim_ns: int = 1_000_000_000
    awaiting: int = None
    since: float = 0.0
    timeouts: int = 0

    def may_step(self, now, last_command_ns):
        """Tell whether the next physics step may run (``now``: steady seconds)."""
        if self.awaiting is None:
            return True
        if last_command_ns is not None and last_command_ns >= self.awaiting:
            self.awaiting = None
            return True
        if now - self.since > self.timeout:
            self.timeouts += 1
            self.awaiting = None
            return True
        return False

    def step(self, now):
        """Advance simulated time by one physics step; at a boundary, start waiting."""
        self.sim_ns += self.step_ns
        if self.sim_ns % self.period_ns == 0:
            self.awaiting, self.since = self.sim_ns, now
        return self.sim_ns


def command_segments(held, inbox, start, elapsed, steps):
    """
    Split ``steps`` physics steps at the commands that arrived during them.

    A real-time plant that wakes less often than it steps (an Imu at 250 Hz over
    1 kHz physics) integrates the steps of the interval since its last wake at
    once. Each command acts from the start of the physics step it arrived in,
    exactly as a plant that woke every step would have applied it.

    Parameters
    ----------
    held : tuple
        The command in force when the interval began.
    inbox : sequence of (float, tuple)
        ``(arrival time, command)`` of the commands received in the interval, in
        order, times on the loop's clock (s).
    start, elapsed : float
        The interval's start on that clock and its length (s).
    steps : int
        Whole physics steps the interval is integrated in.

    Returns
    -------
    list of (tuple, int)
        ``(command, steps)`` in order, the steps adding up to ``steps``; segments
        of no step are left out. The last command is the one to hold next.

    """
    out, first, current = [], 0, held
    for arrival, command in inbox:
        k = steps if elapsed <= 0.0 else int((arrival - start) / elapsed * steps)
        k = min(steps, max(0, k))
        if k > first:
            out.append((current, k - first))
            first = k
        current = command
    if steps > first:
        out.append((current, steps - first))
    return out
