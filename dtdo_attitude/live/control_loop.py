"""
The controller's tick, ROS-free: the one place that decides what flies.

:meth:`ControlLoop.step` takes the Imu samples and reference samples that came
since the last tick, with their stamps and arrival times, and returns the
torque and a :class:`Flag` saying who flew it. The ROS node, ``dtdo replay``
and the tests call it; nothing else decides between flying, predicting,
recovering and zero torque, restarts the observer, rebases the Euler angles or
swaps gains and models.

A tick, in order:

1. A pending parameter change (already checked) takes effect.
2. The samples pass :class:`~.loop.ImuGate`; the newest ``imu_window``
   seconds of them are averaged into one :class:`~.loop.Measurement` at their
   mean stamp (with the default window of 0, the newest sample). Older ones
   at least a period apart (a burst) are measurements of their own, so that
   the DTDO differences samples no further apart than they came; the
   references go into :class:`~.loop.ReferenceBuffer`.
3. Stale or refused inputs mean zero torque, with the reason; the zero is
   recorded as flown, and the observer starts afresh when inputs return. If
   the model's prediction across the gap missed the Euler solution it chose,
   :class:`~.branch.BranchCheck` asks the model's fit which of the two it is.
4. The DTDO takes each measurement over the true interval since the previous
   one (:meth:`~dtdo_attitude.core.controller.DtdoController.measure`); the law
   flies the state predicted for the instant its command acts. A tick without
   a new sample flies the prediction (:attr:`Flag.PREDICT`): Imu rate, phase,
   jitter, bursts and drops are normal input, not disturbances.
5. A tumbling vehicle (attitude error or body rate beyond ``recovery.*``) is
   flown by the quaternion recovery loop; when it hands back, the DTDO starts
   afresh on the Euler angles nearest the reference.
"""

import math
from dataclasses import dataclass, field
from enum import IntEnum

from ..core.controller import DtdoController
from ..core.euler import quaternion_from_euler
from ..core.exceptions import StateError
from ..core.excitation import Excitation, ExcitationSpec, auto_bit_time
from ..core.recovery import RecoveryController, RecoveryGains, RecoverySupervisor
from ..core.trial import GainTrial
from ..core.types import ZERO3
from .branch import BranchCheck, other_solution
from .loop import ImuGate, ReferenceBuffer

_TWO_PI = 2.0 * math.pi
MIN_IMU_RATE = 20.0  # Hz: below this the diagnostics warn


class Flag(IntEnum):
    """Who flew a tick (``dtdo_controller/loop_inputs``, and replay follows it)."""

    ZERO = 0
    """Zero torque: inputs missing, stale or refused, or the loop inactive."""
    FLY = 1
    """The DTDO law, on a new measurement."""
    PREDICT = 2
    """The DTDO law, on the state predicted from an older measurement (no new sample)."""
    RECOVERY = 3
    """The quaternion recovery loop (a tumbling vehicle)."""


@dataclass(frozen=True)
class TickResult:
    """
    What one :meth:`ControlLoop.step` decided.

    Attributes
    ----------
    torque : tuple of float
        Body moment to publish (N m, FLU).
    flag : Flag
        Who flew it.
    reason : str or None
        Why the torque is zero (None when something flew).
    restarted : bool
        The DTDO started with a fresh observer this tick.
    excitation : tuple of float or None
        The identification signal inside ``torque`` (N m), while one runs.

    """

    torque: tuple
    flag: Flag
    reason: str = None
    restarted: bool = False
    excitation: tuple = None


@dataclass(frozen=True)
class LoopOptions:
    """The node options the tick reads (names as the ROS parameters, see ``dtdo params``)."""

    state_timeout: float = 0.05
    reference_timeout: float = 0.2
    max_rate: float = 50.0
    stamp_tolerance: float = 0.5
    recovery_enabled: bool = True
    recovery: RecoveryGains = field(default_factory=RecoveryGains)
    imu_window: float = 0.0
    sysid: ExcitationSpec = field(default_factory=ExcitationSpec)
    warm_restart: float = 0.5

    @classmethod
    def from_values(cls, values):
        """Build from the node's option values (``state_timeout``, ``recovery.*`` ...)."""
        return cls(float(values['state_timeout']), float(values['reference_timeout']),
                   float(values['max_rate']), float(values['stamp_tolerance']),
                   bool(values['recovery.enabled']), RecoveryGains.from_values(values),
                   float(values['imu_window']), ExcitationSpec.from_values(values),
                   float(values.get('warm_restart', cls.warm_restart)))  # older bags lack it


def _rewrap(attitude, target):
    """Shift each angle by whole turns to the one nearest ``target`` (the short way back)."""
    return tuple(a + _TWO_PI * round((t - a) / _TWO_PI) for a, t in zip(attitude, target))


class ControlLoop:
    """
    The tick: inputs in, one torque and one :class:`Flag` out.

    Parameters
    ----------
    model, gains
        The controller's core (:func:`~dtdo_attitude.params.scenario.build_core`).
    options : LoopOptions

    """

    def __init__(self, model, gains, options=LoopOptions()):
        self.options = options
        self.controller = DtdoController(model, gains)
        self.gate = ImuGate(options.max_rate, stamp_tolerance=options.stamp_tolerance)
        self.refs = ReferenceBuffer(stamp_tolerance=options.stamp_tolerance)
        self.recovery = self._recovery()
        self.excitation = self._excitation(options.sysid)
        self.pending = None
        self.trial = None                   # a GainTrial of new gains, while one runs or ran
        self.state_rx = self.ref_rx = None  # arrival (loop clock, s) of the newest accepted
        self.imu_ns = self.ref_ns = 0       # newest stamps taken (accepted or not)
        self.faulted, self.faults, self.restarts, self.predicted = True, 0, 0, 0
        self._restart, self._recovered = True, False
        self._saturated = False             # the last measurement had a rate clipped
        self.branch = BranchCheck()         # after a gap: which Euler solution fits the model
        # A gap of stale inputs no longer than options.warm_restart keeps the estimate.
        self._zero_since, self._warm, self.warm_restarts = None, False, 0
        self.last_restart_warm = False
        self._interval = None               # smoothed interval between accepted samples (s)
        self._burst = None                  # (s since the delivery before, samples) of the last
        self.last = TickResult(ZERO3, Flag.ZERO, 'not started')

    @property
    def model(self):
        """Return the model flown now."""
        return self.controller.model

    def _recovery(self, old=None):
        c = self.controller
        sup = RecoverySupervisor(RecoveryController(c.model, c.gains.command_limit,
                                                    self.options.recovery))
        if old is not None:
            sup.engagements, sup.ticks = old.engagements, old.ticks
        return sup

    def _excitation(self, spec):
        c = self.controller
        return Excitation(spec, c.gains.command_limit, auto_bit_time(c.model))

    # Changes -----------------------------------------------------------------------------
    def request(self, model, gains):
        """Fly ``model`` and ``gains`` from the next tick (the caller checked them)."""
        self.pending = (model, gains)

    def trial_gains(self, model, gains, window, bound, source=''):
        """
        Fly ``model`` and ``gains`` from the next tick on trial (the caller checked them).

        For ``window`` s the tracking error must stay within ``bound`` rad and recovery
        must not engage, or the loop flies what it flew before (:class:`GainTrial`).
        """
        trial = GainTrial(window, bound, (self.controller.model, self.controller.gains),
                          source)
        self.request(model, gains)
        self.trial = trial
        return trial

    def _judge_trial(self, now_ns, recovering):
        trial = self.trial
        if trial is None or trial.state != 'testing':  # no work on the tick once it ended
            return
        status = self.controller.status
        if trial.judge(now_ns, status.tracking_error if status else ZERO3, recovering):
            self.request(*trial.previous)

    def set_options(self, options):
        """Apply node options now (timeouts, limits, recovery)."""
        self.options = options
        self.gate.max_rate = options.max_rate
        self.gate.implausible = 10.0 * options.max_rate
        tol = int(options.stamp_tolerance * 1e9)
        self.gate.stamp_tolerance_ns = self.refs.stamp_tolerance_ns = tol
        self.recovery = self._recovery(self.recovery)
        if options.sysid != self.excitation.spec:  # set again: a new identification run
            self.excitation = self._excitation(options.sysid)

    def activate(self):
        """Start afresh at the next flying tick (activation, after a deactivation)."""
        self._restart, self._warm = True, False

    def _apply_pending(self):
        model, gains = self.pending
        self.pending = None
        old = self.controller
        if model != old.model:  # a new model: the observer restarts, the past flown stays
            self.controller = DtdoController(model, gains)
            self.controller.timeline = old.timeline
            self.controller.timeline.tau = model.motor_time_constant
            self._restart, self._warm = True, False
        else:
            old.set_gains(gains)  # observer memory kept
        if model != old.model or gains.command_limit != old.gains.command_limit:
            self.recovery = self._recovery(self.recovery)

    # Inputs ------------------------------------------------------------------------------
    def _take(self, samples, references, now_ns):
        accepted, rx = [], None
        for stamp, quaternion, rates, arrival in samples:
            self.imu_ns = max(self.imu_ns, int(stamp))
            before = self.gate.stamp
            good = self.gate.check(quaternion, rates, stamp, now_ns)
            if good is not None:
                if before is not None:
                    self._note_interval(good[0] - before)
                accepted.append(good)
                rx = arrival
        if rx is not None:
            if self.state_rx is not None and rx > self.state_rx:
                self._burst = (rx - self.state_rx, len(accepted))
            self.state_rx = rx
        for stamp, angles, arrival in references:
            if self.refs.add(stamp, angles, now_ns):
                self.ref_rx, self.ref_ns = arrival, int(stamp)
        return accepted

    def _note_interval(self, dt_ns):
        dt = dt_ns * 1e-9
        self._interval = dt if self._interval is None else 0.9 * self._interval + 0.1 * dt

    @property
    def imu_rate(self):
        """Return the smoothed rate of the accepted Imu samples (Hz), or None."""
        return None if not self._interval else 1.0 / self._interval

    def _burst_hint(self):
        """Name a stream that delivers its samples in bursts slower than ``state_timeout``."""
        burst, timeout = self._burst, self.options.state_timeout
        if burst is None or burst[1] < 2 or burst[0] < 0.5 * timeout:
            return ''
        return (f' (the imu came {burst[1]} samples at a time, {1e3 * burst[0]:.0f} ms apart: '
                f'raise state_timeout above that)')

    def _stale(self, now, now_ns):
        """Return why the inputs cannot be flown now, or None."""
        o = self.options
        if self.state_rx is None:
            return 'no imu received yet'
        if now - self.state_rx > o.state_timeout:
            return (f'imu stale: {1e3 * (now - self.state_rx):.1f} ms > '
                    f'{1e3 * o.state_timeout:g} ms{self._burst_hint()}')
        lag = (now_ns - self.gate.stamp) * 1e-9
        if lag > o.state_timeout:
            return (f'imu stamps lag the clock: the newest is {1e3 * lag:.1f} ms old '
                    f'(> state_timeout {1e3 * o.state_timeout:g} ms)')
        if self.ref_rx is None:
            return 'no attitude_reference received yet'
        if now - self.ref_rx > o.reference_timeout:
            return (f'attitude_reference stale: {1e3 * (now - self.ref_rx):.1f} ms > '
                    f'{1e3 * o.reference_timeout:g} ms')
        return None

    # The tick ----------------------------------------------------------------------------
    def step(self, now, now_ns, samples=(), references=()):
        """
        Decide one tick; return a :class:`TickResult`.

        Parameters
        ----------
        now : float
            The loop clock (s, steady): timeouts are measured on it.
        now_ns : int
            The ROS clock (ns): stamps are compared with it, the law runs at it.
        samples : iterable of (stamp_ns, quaternion, body_rates, arrival)
            The Imu samples taken since the last tick, oldest first: the header
            stamp (the measurement's instant), (x, y, z, w), rad/s (body, FLU),
            and when it arrived on the loop clock.
        references : iterable of (stamp_ns, angles, arrival)
            The attitude references since the last tick (rad).

        """
        if self.pending is not None:
            self._apply_pending()
        clipped = self.gate.clipped
        accepted = self._take(samples, references, now_ns)
        saturated = self.gate.clipped > clipped
        earlier = []
        if len(accepted) > 1:  # average the newest imu_window seconds of them
            first = accepted[-1][0] - int(self.options.imu_window * 1e9)
            earlier = self._earlier([a for a in accepted if a[0] < first], first)
            accepted = [a for a in accepted if a[0] >= first]
        prediction = self._prediction(accepted) if accepted else None
        measurement = self.gate.measure(accepted, prediction) if accepted else None
        reason = self._stale(now, now_ns)
        if reason is not None:
            return self._zero(now_ns, reason)
        across_gap = self.faulted
        if self.faulted:
            self.faulted, self._restart = False, True
            self._warm = self._zero_since is not None and self.controller.observer.primed \
                and now_ns - self._zero_since <= self.options.warm_restart * 1e9
        ctrl = self.controller
        period = ctrl.model.sample_period
        preview = self.refs.preview(now_ns + ctrl._delay_ns, period, ctrl._delay_ns * 1e-9)
        restarted, fresh = False, measurement is not None
        if fresh and (saturated or self._saturated):
            # A rate clipped to max_rate measures the limit, not the rate: differenced, the
            # DTDO reads the missing rate as a disturbance (on the paper's plant after an Imu
            # gap under its fault, thousands of N m and the vehicle lost). It starts afresh
            # on each such sample and on the first one back within the limit.
            self._restart, self._warm, self._saturated = True, False, saturated
        armed = False
        if self._restart or fresh and not ctrl.observer.primed:
            measurement = self._restart_on(measurement or self.gate.last, preview)
            restarted = True
            if across_gap and measurement is not None:
                armed = self.branch.arm(measurement, prediction, saturated)
        if measurement is not None:
            for m in () if restarted else earlier:  # a burst's older samples, in order
                self._measure(m)
            self._measure(measurement)
            if not armed and self.branch.update(measurement, saturated, ctrl):
                self._switch_branch(preview)
                restarted = True
        last = self.gate.last
        if self.options.recovery_enabled:
            u = self.recovery.step(last.quaternion, last.body_rates,
                                   quaternion_from_euler(*preview.angles[0]))
            if u is not None:  # tumbling: the quaternion/body-rate loop flies it back
                self.excitation.abort('recovery engaged')
                u = ctrl.deliverable(u, last.attitude)
                ctrl.timeline.apply(now_ns + ctrl._delay_ns, u)
                self._judge_trial(now_ns, True)
                return self._done(ctrl.model.torque(u), Flag.RECOVERY, restarted)
            if self.recovery.handed_back:  # back near the reference: the DTDO afresh
                self._rebase(preview)
                restarted = True
        try:
            u = ctrl.command(now_ns, preview)
        except StateError as exc:  # cannot happen after the gates; never crash
            return self._zero(now_ns, str(exc))
        flag = Flag.FLY if fresh else Flag.PREDICT
        if flag is Flag.PREDICT:
            self.predicted += 1
        u, excitation = self._excite(now_ns, u)
        self._judge_trial(now_ns, False)
        return self._done(ctrl.model.torque(u), flag, restarted, excitation)

    def _excite(self, now_ns, u):
        """Add the identification signal (if one runs) to ``u``; record the sum as flown."""
        exc = self.excitation
        if not exc.active or exc.check(self.controller.status.tracking_error):
            return u, None
        e = exc.sample(now_ns)
        if e is None:
            return u, None
        ctrl = self.controller
        limit = ctrl.gains.command_limit
        out = tuple(max(-limit[j], min(limit[j], u[j] + e[j])) for j in range(3))
        ctrl.timeline.apply(now_ns + ctrl._delay_ns, out)  # the observer knows it as flown
        return out, tuple(ctrl.model.torque(e))

    def _earlier(self, older, window_ns):
        """
        Return measurements of the ``older`` samples at least a period apart (a burst's).

        Each one is at least a period after the observer's newest measurement (or
        the one picked before it) and a period before the window's first stamp
        ``window_ns``: the DTDO then differences intervals no shorter than the law's
        period (no more noise than the paper's estimate): an Imu faster than the
        tick is fed its newest sample alone, and a burst each sample it carries.
        """
        observer = self.controller.observer
        if not older or not observer.primed:
            return []
        period = self.controller.period_ns
        previous, out = observer.last[0], []
        for a in older:
            if a[0] - previous >= period and window_ns - a[0] >= period:
                out.append(self.gate.measure([a], self._prediction([a])))
                previous = a[0]
        return out

    def _prediction(self, accepted):
        """Where the Euler angles are expected: the model across a gap, else the last rates."""
        ctrl, last = self.controller, self.gate.last
        if last is None or not ctrl.observer.primed:
            return None
        stamp = accepted[-1][0]
        if stamp - ctrl.observer.last[0] <= 2 * ctrl.period_ns:
            return None
        predicted = ctrl.predict(stamp)
        return None if predicted is None else tuple(predicted[0])

    def _measure(self, m):
        """Feed one measurement to the DTDO, its attitude taken back to the mean stamp."""
        attitude = m.attitude
        if m.spread:  # the mean of an accelerating attitude is off by a * spread / 2
            acc = self._acceleration(m)
            attitude = tuple(attitude[j] - 0.5 * m.spread * acc[j] for j in range(3))
        self.controller.measure(m.stamp_ns, attitude, m.rates)

    def _acceleration(self, m):
        ctrl = self.controller
        f = ctrl.model.coupling(m.rates)
        felt = ctrl.timeline.lagged(m.stamp_ns)
        d2 = ctrl.estimate[1]
        t0, beta = ctrl.model.sample_period, ctrl.model.beta
        return tuple(f[j] + beta[j] * felt[j] + d2[j] / t0 for j in range(3))

    def _restart_on(self, measurement, preview):
        """
        Start the DTDO afresh on ``measurement`` (warm: its estimate kept, after a short gap).

        Its Euler angles keep the branch the continuous tracking (or, across a
        gap, the model's prediction) chose, each angle taken the whole turns
        nearest the reference: the short way back, on the paper's Euler-angle
        plants as on a rigid body.
        """
        warm, self._restart, self._warm = self._warm, False, False
        self.restarts += 1
        self.warm_restarts += warm
        self.last_restart_warm = warm
        self.controller.reset(warm=warm)
        if measurement is None:
            return None
        m = self.gate.last = _replace_attitude(measurement, _rewrap(measurement.attitude,
                                                                    preview.angles[0]))
        return m

    def _switch_branch(self, preview):
        """Take the other Euler solution, which the model fits (:mod:`.branch`); DTDO afresh."""
        last = self.gate.last
        other, _ = other_solution(last.attitude, last.rates)
        self.restarts += 1
        self.controller.reset()
        self._measure(self.gate.rebase(_rewrap(other, preview.angles[0])))

    def _rebase(self, preview):
        """Recovery handed back: the Euler angles nearest the reference, the DTDO afresh."""
        self.restarts += 1
        self.controller.reset()
        self._measure(self.gate.rebase(preview.angles[0]))

    def _zero(self, now_ns, reason):
        """Zero torque, flown as such; the observer restarts when inputs return."""
        if not self.faulted:
            self.faults += 1
            self._zero_since = now_ns
        self.faulted = True
        ctrl = self.controller
        ctrl.timeline.apply(now_ns + ctrl._delay_ns, ZERO3)
        self.last = TickResult(ZERO3, Flag.ZERO, reason)
        return self.last

    def _done(self, torque, flag, restarted, excitation=None):
        self.last = TickResult(tuple(torque), flag, None, restarted, excitation)
        return self.last

    def record(self, now, now_ns):
        """
        Return the tick's inputs as ``dtdo_controller/loop_inputs`` carries them (integers).

        ``(tick ns, newest imu stamp taken, newest reference stamp, flag, age of the
        newest accepted imu sample ns, age of the newest reference ns)``: what
        ``dtdo replay`` needs to take the same decisions (-1 for an age not known).
        """
        def age(rx):
            return -1 if rx is None else int(round((now - rx) * 1e9))

        return (int(now_ns), self.imu_ns, self.ref_ns, int(self.last.flag), age(self.state_rx),
                age(self.ref_rx))

    def stale_cause(self, now, reason, imu_rx):
        """
        Name why the imu is stale when samples still arrive and the gate refuses them.

        ``imu_rx`` is when the newest sample taken (accepted or not) arrived.
        """
        refused = self.gate.refusals()
        timeout = self.options.state_timeout
        if not reason.startswith('imu stale') or not refused or imu_rx is None or \
                now - imu_rx > timeout:
            return reason  # nothing arrives: stale is the cause
        cause, n = max(refused.items(), key=lambda kv: kv[1])
        return (f'imu refused: {n} samples {cause} since the last accepted one, '
                f'{1e3 * (now - self.state_rx):.1f} ms ago (> {1e3 * timeout:g} ms)')

    def diagnostics(self, reason, monitor):
        """
        Return ``(level, message, values)`` of the loop's /diagnostics status.

        ``monitor`` is the node's :class:`~.loop.TickMonitor`. ERROR with the reason
        of a zero torque; WARN while recovering, after missed ticks, or with an Imu
        below :data:`MIN_IMU_RATE`; else OK.
        """
        gate, rec, rate = self.gate, self.recovery, self.imu_rate
        slow = rate is not None and rate < MIN_IMU_RATE
        if reason is None and rec.engaged:
            message = (f'recovering: {rec.status.error_angle:.2f} rad from the reference, '
                       f'{rec.status.rate_norm:.2f} rad/s')
        elif reason is None and slow:
            message = (f'imu at {rate:.1f} Hz, below {MIN_IMU_RATE:g} Hz: flying on the '
                       'prediction between samples')
        else:
            message = reason or 'flying'
        level = 'ERROR' if reason else ('WARN' if monitor.missed or rec.engaged or slow
                                        else 'OK')
        p50, p99, pmax = monitor.percentiles()
        values = {'ticks': monitor.ticks, 'missed_ticks': monitor.missed,
                  'period_p50_ms': _ms(p50), 'period_p99_ms': _ms(p99),
                  'period_max_ms': _ms(pmax), 'imu_accepted': gate.accepted,
                  'imu_rate_hz': 'n/a' if rate is None else f'{rate:.1f}',
                  'imu_dropped': sum(gate.dropped.values()),
                  'reference_dropped': sum(self.refs.dropped.values()),
                  'stale_events': self.faults, 'observer_restarts': self.restarts,
                  'warm_restarts': self.warm_restarts,
                  'predicted_ticks': self.predicted, 'imu_rate_clipped': gate.clipped,
                  'imu_delivery_ms': 'n/a' if self._burst is None else
                  f'{1e3 * self._burst[0]:.1f}',
                  'imu_samples_per_delivery': 'n/a' if self._burst is None else self._burst[1],
                  'recovery_engagements': rec.engagements, 'recovery_ticks': rec.ticks,
                  'euler_solution_checks': self.branch.checks,
                  'euler_solution_switches': self.branch.switches,
                  'discretization': self.controller.gains.discretization,
                  'a1': list(self.controller.gains.a1), 'zeta': list(self.controller.gains.zeta),
                  'lag_compensation': self.controller.gains.lag_compensation,
                  'observer_bandwidth_hz': self.controller.gains.observer_bandwidth,
                  'observer_order': self.controller.gains.observer_order,
                  'estimator_gains': [self.controller.gains.angle_gain,
                                      self.controller.gains.rate_gain],
                  'command_limit': [round(v, 6) for v in self.controller.gains.command_limit],
                  'model_input_delay_ms': 1e3 * self.controller.model.input_delay,
                  'sysid': self.excitation.state,
                  **({} if self.excitation.reason is None else
                     {'sysid_reason': self.excitation.reason}),
                  **{f'imu_dropped.{k}': v for k, v in gate.dropped.items()},
                  **{f'reference_dropped.{k}': v for k, v in self.refs.dropped.items()}}
        return level, message, values

    def deactivate(self, now_ns):
        """Record zero torque as flown from ``now_ns`` (the node stopped publishing)."""
        ctrl = self.controller
        ctrl.timeline.apply(now_ns + ctrl._delay_ns, ZERO3)
        self._restart, self._warm = True, False


def _ms(value):
    return 'n/a' if value is None else f'{1e3 * value:.3f}'


def _replace_attitude(m, attitude):
    from dataclasses import replace

    return replace(m, attitude=attitude)
