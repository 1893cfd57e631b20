"""
Lifecycle node ``dtdo_controller``: the DTDO + backstepping law, ticking every 10 ms.

On the steady clock the tick runs on a thread of its own
(:class:`~dtdo_attitude.live.periodic.PeriodicThread`, absolute deadlines): an
rclpy timer's event crossed rclpy's timer thread and then waited in the
executor's queue behind the 1 kHz Imu. The tick takes the newest Imu itself
from a reader no executor waits on (:class:`~.latest.LatestReader`), so a flood
of Imu runs no Python at all. The callbacks (reference, parameters, lifecycle)
share one lock with the tick and only convert messages. With ``use_sim_time``
the tick is an rclpy timer on the ROS clock.
"""

import sys
import threading
import time
from collections import deque

import numpy as np

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.time import Time
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu
from std_msgs.msg import Int64MultiArray

from . import messages as m
from .latest import LatestReader
from .spinning import locked, loop_clock, run, start_loop
from .params import changes_of, declare
from ..core.controller import DtdoController
from ..core.euler import quaternion_from_euler
from ..core.recovery import RecoveryController, RecoveryGains, RecoverySupervisor
from ..core.exceptions import DtdoError, StateError
from ..params.nodes import CONTROLLER_NODE_DEFAULTS, CONTROLLER_NODE_PARAMETERS
from ..params.table import CONTROLLER_PARAMETERS
from ..live.loop import ImuGate, LoopSupervisor, ReferenceBuffer, TickMonitor, check_change
from ..params.scenario import build_core

NODE_PARAMETERS = CONTROLLER_NODE_PARAMETERS
_SWITCH_INTERVAL = 5e-4  # s: the longest a Python callback keeps the tick from the GIL


class ControllerNode(LifecycleNode):
    """Subscribe ``imu`` and ``attitude_reference``; publish ``torque_command`` every tick."""

    def __init__(self, **kwargs):
        super().__init__('dtdo_controller', **kwargs)
        self.values = declare(self, CONTROLLER_PARAMETERS, CONTROLLER_NODE_DEFAULTS)
        self.opts = declare(self, NODE_PARAMETERS, read_only=('autostart', 'thread_priority'))
        self._specs = {p.name: p for p in NODE_PARAMETERS}
        self._core_specs = {p.name: p for p in CONTROLLER_PARAMETERS}
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._steady = loop_clock(self)  # steady, or the ROS clock with use_sim_time
        self._lock = threading.Lock()
        self._loop = self._pending = None
        self.tick_error = None
        self.active = False
        self.checks = (0, 0.0)  # live stability checks run, the longest (s)
        self.latencies, self.cpu = deque(maxlen=6000), deque(maxlen=6000)
        if self.opts['autostart']:
            self.trigger_configure()
            self.trigger_activate()

    def _now(self):
        return self._steady.now().nanoseconds * 1e-9

    # Lifecycle ------------------------------------------------------------------------
    def on_configure(self, state):
        """Build the core and the ROS entities."""
        model, gains = build_core(self.values)
        self.controller = DtdoController(model, gains)
        self.recovery = RecoverySupervisor(RecoveryController(
            model, gains.command_limit, RecoveryGains.from_values(self.opts)))
        tol = self.opts['stamp_tolerance']
        self.gate = ImuGate(self.opts['max_rate'], stamp_tolerance=tol)
        self.refs = ReferenceBuffer(stamp_tolerance=tol)
        self.supervisor = LoopSupervisor(self.opts['state_timeout'],
                                         self.opts['reference_timeout'],
                                         self.opts['max_held_ticks'])
        self._torque, self._in_step = (0.0, 0.0, 0.0), False
        self.monitor = TickMonitor(model.sample_period)
        self.state = self.state_rx = self.ref_rx = None
        self.imu_ns = self.ref_ns = 0
        self.imu_received = self.imu_superseded = 0
        self._imu_rx = None  # when the newest sample the tick took arrived (steady s)
        self._last_take = -float('inf')
        self._flown = False
        # The tick's four messages, serialized from templates and patched: building and
        # converting message objects was most of a tick's CPU.
        zero = m.wrench_stamped(Time().to_msg(), (0.0, 0.0, 0.0))
        self._out = {'torque': m.StampedWriter(zero, (3, 3)),
                     'inputs': m.Int64Writer(m.loop_inputs(0, 0, 0, False)),
                     'est': m.StampedWriter(m.vector3_stamped(zero.header.stamp, (0, 0, 0)),
                                            (0, 3))}
        self._last_diag, self._last_log = -1e9, -1e9
        self.pub_torque = self.create_lifecycle_publisher(WrenchStamped, 'torque_command',
                                                          m.RELIABLE_QOS)
        self.pub_est = self.create_lifecycle_publisher(
            Vector3Stamped, 'dtdo_controller/disturbance_estimate', m.RELIABLE_QOS)
        self.pub_err = self.create_lifecycle_publisher(
            Vector3Stamped, 'dtdo_controller/tracking_error', m.RELIABLE_QOS)
        self.pub_diag = self.create_lifecycle_publisher(DiagnosticArray, '/diagnostics', 10)
        self.pub_inputs = self.create_lifecycle_publisher(
            Int64MultiArray, 'dtdo_controller/loop_inputs', m.RELIABLE_QOS)
        # No callback: DDS keeps the newest sample and the tick takes it (copy-latest), so
        # that an Imu flood runs no Python and cannot starve the tick.
        self.sub_imu = LatestReader(self, Imu, 'imu')
        self.sub_ref = self.create_subscription(Vector3Stamped, 'attitude_reference',
                                                self._on_reference, m.RELIABLE_QOS)
        self._log_stability()
        self._start_loop(model.sample_period)
        return TransitionCallbackReturn.SUCCESS

    def _start_loop(self, period):
        """Tick every ``period`` s: a thread of its own, or a ROS-clock timer (sim time)."""
        sim = self.get_parameter('use_sim_time').value
        if not sim:  # a Python callback on the executor's thread (a live stability check
            # runs for milliseconds) holds the GIL up to the switch interval once the tick wakes
            sys.setswitchinterval(min(sys.getswitchinterval(), _SWITCH_INTERVAL))
        self._loop = start_loop(self, period, self._on_tick, self._lock, self._tick_failed,
                                'tick', clock=self._steady if sim else None)

    def _stop_loop(self):
        """Stop ticking: after this returns no tick runs (unless called from the tick)."""
        if self._loop is not None:
            self._loop.stop()
            self._loop = None

    def _tick_failed(self, exc):
        """Publish zero torque and report the exception that stopped the tick (never silent)."""
        if not self.context.ok():
            return
        self.tick_error = f'{type(exc).__name__}: {exc}'
        self.get_logger().error(f'the control loop stopped: {self.tick_error}')
        self.publish_zero_torque()
        try:  # one last status, ERROR with the cause (the tick published them)
            self._publish_diagnostics(self.get_clock().now().to_msg(),
                                      f'control loop stopped: {self.tick_error}')
        except Exception:  # noqa: B902 - the state that broke the tick may break this too
            pass

    def destroy_node(self):
        """Stop the tick, then destroy the node."""
        self._stop_loop()
        if hasattr(self, 'sub_imu'):
            self.sub_imu.destroy()
        return super().destroy_node()

    def _log_stability(self):
        """
        Say how stable the configured loop is, by the analysis a live change must pass.

        This also does, before the first tick, what would otherwise stall the loop
        the first time: rclpy's first log call scans every loaded module for its
        caller's file (50 ms measured, 90 ms in the soak), and the analysis's first
        run imports and probes.
        """
        ok, reason, _, _ = self._check(self.values, {})
        log = self.get_logger()
        where = (f"({self.opts['stability_check.plant']} plant, delay "
                 f"{self.opts['stability_check.delay']:g} T0)")
        if ok:
            log.info(f'configured: {reason} {where}')
        else:  # the user's own configuration flies, but not silently
            log.warn(f'configured gains fail the live check {where}: {reason}')

    def on_activate(self, state):
        """Start flying on the next tick (observer fresh)."""
        with self._lock:
            self.controller.reset()
            self.active = True
        return super().on_activate(state)

    def publish_zero_torque(self):
        """Publish one zero torque now (deactivate, shutdown, exit), whatever the loop does."""
        pub = getattr(self, 'pub_torque', None)
        if pub is not None and self.active:
            try:
                pub.publish(m.wrench_stamped(self.get_clock().now().to_msg(), (0, 0, 0)))
            except Exception:  # noqa: B902 - the context may already be going down
                pass

    def on_deactivate(self, state):
        """Publish zero torque and stop publishing; a managed stack takes over."""
        with self._lock:  # no tick between the zero and the stop
            self.publish_zero_torque()
            self.active = False
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        """Destroy the ROS entities."""
        self._stop_loop()
        self.sub_imu.destroy()
        self.destroy_subscription(self.sub_ref)
        for pub in (self.pub_torque, self.pub_est, self.pub_err, self.pub_diag,
                    self.pub_inputs):
            self.destroy_lifecycle_publisher(pub)
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        """Leave with zero torque."""
        self._stop_loop()
        self.publish_zero_torque()
        self.active = False
        return TransitionCallbackReturn.SUCCESS

    # Callbacks: conversions only -------------------------------------------------------
    def _take_imu(self, now, now_ns):
        """
        Decode and gate the newest Imu received since the last tick.

        ``now`` is the loop clock (s), ``now_ns`` the ROS clock. When the sample
        arrived comes from DDS's reception stamp (system time) as an age, and is
        never before the last take (which would have taken it): a wall-clock step
        cannot make a fresh sample look stale.
        """
        sample, since = self.sub_imu.take(), self._last_take
        self._last_take = now
        if sample is None:
            return
        self.imu_received += sample.published
        self.imu_superseded += sample.published - 1  # overwritten before a tick took one
        rx = min(now, max(since, now - (time.time_ns() - sample.received_ns) * 1e-9))
        self._imu_rx = rx
        fields = m.imu_from_cdr(sample.data)
        if fields is None:  # not plain CDR: the general path
            msg = deserialize_message(sample.data, Imu)
            fields = (m.stamp_nanoseconds(msg.header.stamp), *m.imu_fields(msg))
        stamp, quat, rates = fields
        state = self.gate.accept(quat, rates, stamp, now_ns)
        if state is not None:
            self.state, self.state_rx, self.imu_ns = state, rx, stamp

    @locked
    def _on_reference(self, msg):
        stamp = m.stamp_nanoseconds(msg.header.stamp)
        if self.refs.add(stamp, m.vector3_values(msg), self.get_clock().now().nanoseconds):
            self.ref_rx, self.ref_ns = self._now(), stamp

    def _on_set_parameters(self, params):
        try:
            options = {k: self._specs[k].coerce(v)
                       for k, v in changes_of(params, NODE_PARAMETERS).items()}
            RecoveryGains.from_values({**self.opts, **options})
        except DtdoError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        changes = changes_of(params, CONTROLLER_PARAMETERS)
        if changes:
            # rclpy calls this once per parameter of a set_parameters call, and a tick may not
            # have applied the last accepted change yet: check against what will be flown, the
            # applied values plus every accepted change, never against the applied ones alone
            # (that let two changes, each fine with the old value of the other, fly together
            # unchecked: the soak lost the vehicle that way).
            with self._lock:
                base = self._pending[2] if self._pending is not None else self.values
            t0 = time.perf_counter()
            ok, reason, model, gains = self._check(base, changes)
            # The check runs on the executor's thread, beside the tick (a timer's tick, with
            # use_sim_time, waits for it): how long it took is a diagnostic.
            self.checks = (self.checks[0] + 1, max(self.checks[1], time.perf_counter() - t0))
            if not ok:
                return SetParametersResult(successful=False, reason=reason)
            merged = dict(base)
            merged.update({k: self._core_specs[k].coerce(v) for k, v in changes.items()})
            with self._lock:
                self._pending = (model, gains, merged)
        if options:
            with self._lock:
                self._apply_options(options)
        return SetParametersResult(successful=True)

    def _check(self, base, changes):
        """Run the live stability check of ``changes`` over ``base`` with the node's options."""
        return check_change(base, changes, self.opts['stability_check.plant'],
                            self.opts['stability_check.delay'],
                            self.opts['stability_check.inertia_ratio'])

    def _apply_options(self, options):
        """Apply node options live (every one but autostart, which is read-only)."""
        self.opts.update(options)
        if not hasattr(self, 'gate'):
            return  # not configured yet: on_configure reads self.opts
        tol_ns = int(self.opts['stamp_tolerance'] * 1e9)
        self.gate.max_rate = self.opts['max_rate']
        self.gate.implausible = 10.0 * self.opts['max_rate']
        self.gate.stamp_tolerance_ns = self.refs.stamp_tolerance_ns = tol_ns
        self.supervisor.state_timeout = self.opts['state_timeout']
        self.supervisor.reference_timeout = self.opts['reference_timeout']
        self.supervisor.max_held_ticks = self.opts['max_held_ticks']
        self._rebuild_recovery()

    def _rebuild_recovery(self):
        """Recovery with the options and the model now flown (its counters kept)."""
        old, c = self.recovery, self.controller
        self.recovery = RecoverySupervisor(RecoveryController(
            c.model, c.gains.command_limit, RecoveryGains.from_values(self.opts)),
            engagements=old.engagements, ticks=old.ticks)

    def _apply_pending(self):
        model, gains, self.values = self._pending
        self._pending = None
        if model != self.controller.model:
            self.controller = DtdoController(model, gains)  # new model: observer restarts
            if model.sample_period != self.monitor.period:
                self._stop_loop()  # from the tick itself: this thread ends after this tick
                self._start_loop(model.sample_period)
                self.monitor = TickMonitor(model.sample_period)
        else:
            self.controller.set_gains(gains)  # observer memory kept
        if self.controller.gains.command_limit != self.recovery.controller.command_limit or \
                model != self.recovery.controller.model:
            self._rebuild_recovery()

    def _on_tick(self):
        cpu0, now = time.thread_time(), self._now()
        self.monitor.tick(now)
        ros_now = self.get_clock().now()
        self._take_imu(now, ros_now.nanoseconds)
        if not self.active:
            return
        if self._pending is not None:
            self._apply_pending()
        fly, reason, reset = self.supervisor.decide(now, self.state_rx, self.ref_rx)
        if not fly and self.state_rx is not None and now - self.state_rx > \
                self.supervisor.state_timeout:
            reason = self._stale_cause(now, reason)
        torque, ran, flag, in_step = (0.0, 0.0, 0.0), False, 0, False
        if fly:
            # Loop statistics count from the first flying tick, also one with no fault before
            # it (inputs that flowed before the activation): tied to the first recovery from
            # a fault instead, they restarted mid-flight (the soak saw 2988 of 4121 ticks).
            if not self._flown:
                self._flown = True
                self.monitor = TickMonitor(self.monitor.period)
                self.monitor.tick(now)
            if reset:
                self.get_logger().info('inputs fresh: observer reset, flying')
            mode, _ = self.supervisor.sample(self.imu_ns)
            if mode == 'fly':
                t0 = self.controller.model.sample_period
                preview = self.refs.preview(ros_now.nanoseconds, t0)
                u = self.recovery.step(*self.gate.sample, quaternion_from_euler(
                    *preview.angles[0])) if self.opts['recovery.enabled'] else None
                if u is not None:  # tumbling: the quaternion/body-rate loop flies it back
                    torque, flag = self.controller.model.torque(u), 3
                else:
                    if not self._in_step:  # memory from before a gap, recovery or activation
                        self.controller.reset()
                        # The Euler angles nearest the reference: the short way back to it.
                        self.state = self.gate.rebase(preview.angles[0])
                    try:
                        u = self.controller.update(self.state, preview)
                        torque, ran, flag = self.controller.model.torque(u), True, 1
                    except StateError as exc:  # cannot happen after the gates; never crash
                        reason = str(exc)
            elif mode == 'hold':  # no new imu sample: the last command again, and the
                torque, flag = self._torque, 2  # observer coasts on its own prediction
                if self._in_step:  # the law's memory stays in step: no reset on return
                    self.controller.coast(self.controller.status.command)
                    in_step = True
            else:
                reason = (f'imu frozen: no new sample for {self.supervisor.held} ticks '
                          f'(max_held_ticks {self.supervisor.max_held_ticks})')
        self._torque, self._in_step = torque, ran or in_step
        out, now_ns = self._out, ros_now.nanoseconds
        self.pub_torque.publish(out['torque'].write(now_ns, torque))
        self.pub_inputs.publish(out['inputs'].write((now_ns, self.imu_ns, self.ref_ns, flag)))
        if reason is not None and now - self._last_log > 1.0:
            self._last_log = now
            self.get_logger().error(f'zero torque: {reason}')
        if ran:
            st = self.controller.status
            self.pub_est.publish(out['est'].write(now_ns, st.d2_hat_command))
            self.pub_err.publish(out['est'].write(now_ns, st.tracking_error))
            self.latencies.append((now_ns - self.imu_ns) * 1e-9)
        if now - self._last_diag >= 1.0:
            self._last_diag = now
            self._publish_diagnostics(ros_now.to_msg(), reason)
        self.cpu.append(time.thread_time() - cpu0)

    def _stale_cause(self, now, reason):
        """Name why the imu is stale when samples still arrive and the gate refuses them."""
        refused = self.gate.refusals()
        if not refused or self._imu_rx is None or now - self._imu_rx > \
                self.supervisor.state_timeout:
            return reason  # nothing arrives: stale is the cause
        cause, n = max(refused.items(), key=lambda kv: kv[1])
        limit = 1e3 * self.supervisor.state_timeout
        return (f'imu refused: {n} samples {cause} since the last accepted one, '
                f'{1e3 * (now - self.state_rx):.1f} ms ago (> {limit:g} ms)')

    def _publish_diagnostics(self, stamp, reason):
        p50, p99, pmax = self.monitor.percentiles()
        rec = self.recovery
        if reason is None and rec.engaged:
            reason_ok = (f'recovering: {rec.status.error_angle:.2f} rad from the reference, '
                         f'{rec.status.rate_norm:.2f} rad/s')
        else:
            reason_ok = 'flying'
        level = 'ERROR' if reason else ('WARN' if self.monitor.missed or rec.engaged else 'OK')
        values = {'ticks': self.monitor.ticks, 'missed_ticks': self.monitor.missed,
                  'period_p50_ms': _ms(p50), 'period_p99_ms': _ms(p99),
                  'period_max_ms': _ms(pmax), 'imu_received': self.imu_received,
                  'imu_superseded': self.imu_superseded, 'imu_accepted': self.gate.accepted,
                  'imu_dropped': sum(self.gate.dropped.values()),
                  'reference_dropped': sum(self.refs.dropped.values()),
                  'stale_events': self.supervisor.faults,
                  'imu_rate_clipped': self.gate.clipped,
                  'imu_held_ticks': self.supervisor.held_ticks,
                  'imu_frozen_events': self.supervisor.frozen_events,
                  'recovery_engagements': rec.engagements, 'recovery_ticks': rec.ticks,
                  'latency_p50_ms': _ms(_pct(self.latencies, 50)),
                  'latency_p99_ms': _ms(_pct(self.latencies, 99)),
                  'cpu_per_tick_p50_us': _us(_pct(self.cpu, 50)),
                  'cpu_per_tick_p99_us': _us(_pct(self.cpu, 99)),
                  'tick_wake_late_max_ms': _ms(getattr(self._loop, 'latest_wake', None)),
                  'tick_step_max_ms': _ms(getattr(self._loop, 'longest_step', None)),
                  'parameter_checks': self.checks[0],
                  'thread_priority': getattr(self, 'thread_priority', 0),
                  'parameter_check_max_ms': _ms(self.checks[1] if self.checks[0] else None),
                  'discretization': self.controller.gains.discretization,
                  **{f'imu_dropped.{k}': v for k, v in self.gate.dropped.items()},
                  **{f'reference_dropped.{k}': v for k, v in self.refs.dropped.items()}}
        self.pub_diag.publish(m.diagnostics(stamp, f'{self.get_fully_qualified_name()}: control '
                                            'loop', level, reason or reason_ok, values))


def _ms(value):
    return 'n/a' if value is None else f'{1e3 * value:.3f}'


def _us(value):
    return 'n/a' if value is None else f'{1e6 * value:.1f}'


def _pct(values, q):
    return float(np.percentile(values, q)) if values else None


def _stop(node):
    """Leave the vehicle with zero torque on SIGINT, SIGTERM and shutdown (the dead-man)."""
    node._stop_loop()  # no tick after the zero
    node.publish_zero_torque()


def main(args=None):
    """Run ``dtdo_controller`` until shut down; publish zero torque on the way out."""
    run(ControllerNode, args, on_exit=_stop)


if __name__ == '__main__':
    main()
