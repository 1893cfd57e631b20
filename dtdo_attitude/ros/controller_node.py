"""
Lifecycle node ``dtdo_controller``: the DTDO + backstepping law, ticking every 10 ms.

Every decision is :meth:`~dtdo_attitude.live.control_loop.ControlLoop.step`'s;
the node converts messages and hands them over. On the steady clock the tick
runs on a thread of its own (:class:`~dtdo_attitude.live.periodic.PeriodicThread`,
absolute deadlines) and takes the Imu samples since the last tick itself from a
reader no executor waits on (:class:`~.latest.LatestReader`, keep last 32): an
Imu flood runs no Python, and the work per tick is bounded. The callbacks
(reference, parameters, lifecycle) share one lock with the tick and only
convert messages. With ``use_sim_time`` the tick is an rclpy timer on the ROS
clock.
"""

import sys
import threading
import time
from collections import deque

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.serialization import deserialize_message
from rclpy.time import Time
from sensor_msgs.msg import Imu
from std_msgs.msg import Int64MultiArray

from . import messages as m
from .gain_trial import TrialService
from .latest import LatestReader
from .params import changes_of, declare
from .spinning import locked, loop_clock, run, start_loop
from ..core.exceptions import DtdoError
from ..core.excitation import refusal
from ..live.control_loop import ControlLoop, Flag, LoopOptions
from ..live.loop import TickMonitor, check_change
from ..params.nodes import (CONTROLLER_NODE_DEFAULTS, CONTROLLER_NODE_PARAMETERS,
                            controller_defaults)
from ..params.scenario import DESIGNED, as_manual, build_core, design_of, with_changes
from ..params.table import CONTROLLER_PARAMETERS

NODE_PARAMETERS = CONTROLLER_NODE_PARAMETERS
_SWITCH_INTERVAL = 5e-4  # s: the longest a Python callback keeps the tick from the GIL


def _given_designed(values):
    """Return the designed parameters whose values differ from the node's defaults."""
    def norm(v):
        return tuple(v) if isinstance(v, (list, tuple)) else v
    defaults = controller_defaults()
    return [k for k in DESIGNED if norm(values[k]) != norm(defaults[k])]


class ControllerNode(LifecycleNode):
    """Subscribe ``imu`` and ``attitude_reference``; publish ``torque_command`` every tick."""

    def __init__(self, **kwargs):
        super().__init__('dtdo_controller', **kwargs)
        self.values = declare(self, CONTROLLER_PARAMETERS, CONTROLLER_NODE_DEFAULTS)
        self.opts = declare(self, NODE_PARAMETERS, read_only=('autostart', 'thread_priority'))
        self._specs = {p.name: p for p in NODE_PARAMETERS + CONTROLLER_PARAMETERS}
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._steady = loop_clock(self)  # steady, or the ROS clock with use_sim_time
        self._lock = threading.Lock()
        self._loop = self._pending = self.loop = None
        self.tick_error, self.active = None, False
        self.checks = (0, 0.0)  # live stability checks run, the longest (s)
        self.latencies, self.cpu = deque(maxlen=6000), deque(maxlen=6000)
        self.trials = TrialService(self)  # dtdo_controller/apply_tuned
        if self.opts['autostart']:
            self.trigger_configure()
            self.trigger_activate()

    def _now(self):
        return self._steady.now().nanoseconds * 1e-9

    # Lifecycle ------------------------------------------------------------------------
    def on_configure(self, state):
        """Build the loop and the ROS entities."""
        self.loop = ControlLoop(*build_core(self.values), LoopOptions.from_values(self.opts))
        self.monitor = TickMonitor(self.loop.model.sample_period)
        self.imu_received = self.imu_superseded = 0
        self._refs, self._imu_rx, self._last_take = [], None, -float('inf')
        self._flown, self._last_diag, self._last_log = False, -1e9, -1e9
        # The tick's messages are serialized from templates and patched: building and
        # converting message objects was most of a tick's CPU.
        zero = m.wrench_stamped(Time().to_msg(), (0.0, 0.0, 0.0))
        self._out = {'torque': m.StampedWriter(zero, (3, 3)),
                     'inputs': m.Int64Writer(m.loop_inputs()),
                     'vec': m.StampedWriter(m.vector3_stamped(zero.header.stamp, (0, 0, 0)),
                                            (0, 3))}
        pub = self.create_lifecycle_publisher
        self.pub_torque = pub(WrenchStamped, 'torque_command', m.RELIABLE_QOS)
        self.pub_est = pub(Vector3Stamped, 'dtdo_controller/disturbance_estimate',
                           m.RELIABLE_QOS)
        self.pub_err = pub(Vector3Stamped, 'dtdo_controller/tracking_error', m.RELIABLE_QOS)
        self.pub_diag = pub(DiagnosticArray, '/diagnostics', 10)
        self.pub_inputs = pub(Int64MultiArray, 'dtdo_controller/loop_inputs', m.RELIABLE_QOS)
        self.pub_sysid = pub(Vector3Stamped, 'dtdo_controller/sysid_excitation', m.RELIABLE_QOS)
        self._sysid_state = None
        self.sub_imu = LatestReader(self, Imu, 'imu')  # no callback: the tick takes them
        self.sub_ref = self.create_subscription(Vector3Stamped, 'attitude_reference',
                                                self._on_reference, m.RELIABLE_QOS)
        self._log_stability()
        self._start_loop(self.loop.model.sample_period)
        return TransitionCallbackReturn.SUCCESS

    def _start_loop(self, period):
        """Tick every ``period`` s: a thread of its own, or a ROS-clock timer (sim time)."""
        sim = self.get_parameter('use_sim_time').value
        if not sim:  # a callback on the executor's thread holds the GIL up to the interval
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
        where = (f"({self.opts['stability_check.plant']} plant, delay "
                 f"{self.opts['stability_check.delay']:g} T0)")
        d = design_of(self.values)
        if d is not None:
            self.get_logger().info(f'gains: auto: {d.summary()}')
            given = _given_designed(self.values)
            if given:  # the user typed them, the design flies: say so
                self.get_logger().warn(
                    f'{", ".join(given)} set but gains is auto: the designed values fly; '
                    'add -p gains:=manual to fly yours')
        if ok:
            self.get_logger().info(f'configured: {reason} {where}')
        else:  # the user's own configuration flies, but not silently
            self.get_logger().warn(f'configured gains fail the live check {where}: {reason}')

    def on_activate(self, state):
        """Start flying on the next tick (observer fresh)."""
        with self._lock:
            self.loop.activate()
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
            self.loop.deactivate(self.get_clock().now().nanoseconds)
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
    def _take_imu(self, now):
        """
        Decode the Imu samples received since the last tick: ``(stamp, q, rates, arrival)``.

        When a sample arrived comes from DDS's reception stamp (system time) as an
        age on the loop clock, never before the last take (which would have taken
        it): a wall-clock step cannot make a fresh sample look stale.
        """
        since, self._last_take = self._last_take, now
        out, wall = [], time.time_ns()
        for sample in self.sub_imu.take_all():
            self.imu_received += sample.published
            self.imu_superseded += sample.published - 1  # overwritten before a tick took it
            self._imu_rx = rx = min(now, max(since, now - (wall - sample.received_ns) * 1e-9))
            fields = m.imu_from_cdr(sample.data)
            if fields is None:  # not plain CDR: the general path
                msg = deserialize_message(sample.data, Imu)
                fields = (m.stamp_nanoseconds(msg.header.stamp), *m.imu_fields(msg))
            out.append((*fields, rx))
        return out

    @locked
    def _on_reference(self, msg):
        self._refs.append((m.stamp_nanoseconds(msg.header.stamp), m.vector3_values(msg),
                           self._now()))

    def _on_set_parameters(self, params):
        if getattr(self, 'trials', None) is not None and self.trials.committing:
            return SetParametersResult(successful=True)  # a kept trial: checked and flying
        try:
            options = {k: self._specs[k].coerce(v)
                       for k, v in changes_of(params, NODE_PARAMETERS).items()}
            loop_options = LoopOptions.from_values({**self.opts, **options})
        except DtdoError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if self.loop is not None and ('sysid.amplitude' in options or 'sysid.axes' in options):
            why = refusal(loop_options.sysid, self.loop.controller.gains.command_limit)
            if why is not None:
                return SetParametersResult(successful=False, reason=why)
        changes = changes_of(params, CONTROLLER_PARAMETERS)
        designed = sorted(set(changes) & set(DESIGNED))
        mode = changes.get('gains', self.values['gains'] if self._pending is None
                           else self._pending['gains'])
        if designed and mode == 'auto':
            return SetParametersResult(successful=False, reason=(
                f'{", ".join(designed)}: gains is auto (designed from the physics); set gains '
                'to manual to fly explicit ones'))
        if changes:
            # rclpy calls this once per parameter of a set_parameters call, and a tick may not
            # have taken the last accepted change yet: check against what will be flown.
            with self._lock:
                base = self._pending if self._pending is not None else self.values
            if changes.get('gains') == 'manual':  # keep flying the design until told otherwise
                base = as_manual(base)
            t0 = time.perf_counter()
            ok, reason, model, gains = self._check(base, changes)
            # The check runs on the executor's thread, beside the tick: its time is reported.
            self.checks = (self.checks[0] + 1, max(self.checks[1], time.perf_counter() - t0))
            if not ok:
                return SetParametersResult(successful=False, reason=reason)
            with self._lock:
                self._pending = with_changes(base, {k: self._specs[k].coerce(v)
                                                    for k, v in changes.items()})
                if self.loop is not None:
                    self.loop.request(model, gains)
        if options:
            with self._lock:
                self.opts.update(options)
                if self.loop is not None:
                    self.loop.set_options(loop_options)
        return SetParametersResult(successful=True)

    def _check(self, base, changes):
        """Run the live stability check of ``changes`` over ``base`` with the node's options."""
        return check_change(base, changes, self.opts['stability_check.plant'],
                            self.opts['stability_check.delay'],
                            self.opts['stability_check.inertia_ratio'])

    # The tick: inputs to the loop, its answer to messages ----------------------------------
    def _on_tick(self):
        cpu0, now = time.thread_time(), self._now()
        self.monitor.tick(now)
        ros_now = self.get_clock().now()
        now_ns = ros_now.nanoseconds  # the law's instant: when the tick runs
        samples, (refs, self._refs) = self._take_imu(now), (self._refs, [])
        if not self.active:
            return
        loop, period = self.loop, self.loop.model.sample_period
        if self._pending is not None:  # the loop takes the requested change this tick
            self.values, self._pending = self._pending, None
        res = loop.step(now, now_ns, samples, refs)
        if loop.model.sample_period != period:  # a new T0: this thread ends after this tick
            self._stop_loop()
            self._start_loop(loop.model.sample_period)
            self.monitor = TickMonitor(loop.model.sample_period)
        if res.flag is not Flag.ZERO and not self._flown:  # statistics from the first flight
            self._flown, self.monitor = True, TickMonitor(self.monitor.period)
            self.monitor.tick(now)
        if res.restarted:
            self.get_logger().info('inputs fresh: observer re-primed, estimate kept, flying'
                                   if loop.last_restart_warm else
                                   'inputs fresh: observer reset, flying')
        out = self._out
        self.pub_torque.publish(out['torque'].write(now_ns, res.torque))
        self.pub_inputs.publish(out['inputs'].write(loop.record(now, now_ns)))
        reason = res.reason
        if reason is not None:
            reason = loop.stale_cause(now, reason, self._imu_rx)
            if now - self._last_log > 1.0:
                self._last_log = now
                self.get_logger().error(f'zero torque: {reason}')
        if res.flag in (Flag.FLY, Flag.PREDICT):
            st = loop.controller.status
            self.pub_est.publish(out['vec'].write(now_ns, st.d2_hat_command))
            self.pub_err.publish(out['vec'].write(now_ns, st.tracking_error))
            self.latencies.append((now_ns - loop.gate.last.newest_ns) * 1e-9)
        if res.excitation is not None:
            self.pub_sysid.publish(out['vec'].write(now_ns, res.excitation))
        if loop.excitation.state != self._sysid_state:
            self._log_sysid(loop.excitation)
        if now - self._last_diag >= 1.0:
            self._last_diag = now
            self._publish_diagnostics(ros_now.to_msg(), reason)
        self.cpu.append(time.thread_time() - cpu0)

    def _log_sysid(self, exc):
        """Say when an identification run starts, ends or is aborted."""
        self._sysid_state, spec, log = exc.state, exc.spec, self.get_logger()
        axes = ', '.join(('roll', 'pitch', 'yaw')[i] for i in exc.axes)
        if exc.state == 'armed':
            log.info(f'sysid: {axes} to be excited at {spec.amplitude:g} of the command limit, '
                     f'{spec.duration:g} s each, {1e3 * exc.bit_time:g} ms bits, after '
                     f'{spec.start_delay:g} s of flight')
        elif exc.state == 'running':
            log.info(f'sysid: excitation running ({axes}); record '
                     'dtdo_controller/sysid_excitation and run dtdo identify on the bag')
        elif exc.state == 'done' and exc.start_ns is not None:
            log.info('sysid: excitation done')
        elif exc.state == 'aborted':
            log.warn(f'sysid: excitation aborted: {exc.reason}')
        elif exc.state == 'refused':
            log.error(f'sysid: not excited: {exc.reason}')

    def _publish_diagnostics(self, stamp, reason):
        level, message, values = self.loop.diagnostics(reason, self.monitor)
        p50, p99 = _pct(self.latencies, 50), _pct(self.latencies, 99)
        c50, c99 = _pct(self.cpu, 50), _pct(self.cpu, 99)
        values.update({
            'imu_received': self.imu_received, 'imu_superseded': self.imu_superseded,
            'latency_p50_ms': _ms(p50), 'latency_p99_ms': _ms(p99),
            'cpu_per_tick_p50_us': _us(c50), 'cpu_per_tick_p99_us': _us(c99),
            'tick_wake_late_max_ms': _ms(getattr(self._loop, 'latest_wake', None)),
            'tick_step_max_ms': _ms(getattr(self._loop, 'longest_step', None)),
            'parameter_checks': self.checks[0],
            'parameter_check_max_ms': _ms(self.checks[1] if self.checks[0] else None),
            'thread_priority': getattr(self, 'thread_priority', 0), **self.trials.status()})
        self.pub_diag.publish(m.diagnostics(stamp, f'{self.get_fully_qualified_name()}: control '
                                            'loop', level, message, values))


def _ms(value):
    return 'n/a' if value is None else f'{1e3 * value:.3f}'


def _us(value):
    return 'n/a' if value is None else f'{1e6 * value:.1f}'


def _pct(values, q):
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q / 100.0 * len(ordered)))]


def _stop(node):
    """Leave the vehicle with zero torque on SIGINT, SIGTERM and shutdown (the dead-man)."""
    node._stop_loop()  # no tick after the zero
    node.publish_zero_torque()


def main(args=None):
    """Run ``dtdo_controller`` until shut down; publish zero torque on the way out."""
    run(ControllerNode, args, on_exit=_stop, name='controller')


if __name__ == '__main__':
    main()
