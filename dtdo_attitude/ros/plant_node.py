"""
Node ``quad_plant_sim``: the continuous plant in real time, standing in for the vehicle.

``mode: realtime`` integrates the core's plant (the paper's continuous model, or
the rigid body) exactly from event to event (:class:`~dtdo_attitude.sim.stream.ImuStream`):
each command from the instant it arrived, each Imu sample at its own instant
with the configured timing (``imu_rate``, ``imu_latency``, ``imu_jitter``,
``imu_drop``, ``imu_burst``, seeded by ``seed``), stamped with that instant.
``mode: paper`` steps the paper's Euler model once per received command, to
reproduce the paper through the ROS loop; its Imu is stamped one period after
the command, the instant its state stands for.

Real time on the steady clock runs the physics on a thread of its own
(:class:`~dtdo_attitude.live.periodic.PeriodicThread`), one wake-up per Imu
sample (or per ``physics_rate`` period when the Imu timing needs it); the
callbacks (commands, services, parameters, diagnostics) share one lock with it.
Lockstep and ``use_sim_time`` keep an rclpy timer, which follows the ROS clock.
"""

import math
import threading
from collections import deque
from dataclasses import replace

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu
from std_srvs.srv import SetBool, Trigger

from . import messages as m
from .spinning import clock_readers, locked, loop_clock, run, start_loop
from .params import changes_of, declare, read
from ..core.euler import quaternion_from_euler
from ..core.exceptions import DtdoError, ScenarioError
from ..params.nodes import PLANT_NODE_DEFAULTS, PLANT_PARAMETERS
from ..params.scenario import from_values
from ..params.table import ALL_PARAMETERS
from ..sim import build
from ..sim.disturbances import NoDisturbance
from ..sim.faults import NoFault
from ..live.loop import Lockstep
from ..sim.plants import EulerPlant
from ..sim.sensor import TimingSpec
from ..sim.stream import ImuStream, truth

_NO_NOISE = (0.0, 0.0, 0.0)
_TIMING = ('imu_rate', 'imu_latency', 'imu_jitter', 'imu_drop', 'imu_burst')


class PlantNode(Node):
    """Publish ``imu`` and the truth; take ``torque_command``; serve fault services."""

    def __init__(self, **kwargs):
        super().__init__('quad_plant_sim', **kwargs)
        self.values = declare(self, PLANT_PARAMETERS, PLANT_NODE_DEFAULTS,
                              read_only=('mode', 'plant', 'frame_id', 'world_frame_id',
                                         'publish_clock'))
        self._lock, self._physics, self.physics_error = threading.Lock(), None, None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._steady = loop_clock(self)  # steady, or the ROS clock with use_sim_time
        self._now, self._ros_ns = clock_readers(self)  # the same two clocks, read fast
        self.scenario = self._scenario(self.values)
        self.paper = self.values['mode'] == 'paper'
        self.plant = EulerPlant(self.scenario.model) if self.paper else \
            build.plant(self.scenario)
        self._imu = None  # the Imu's serialized template (built on the first sample)
        ns = self.get_namespace().strip('/')
        self.frame = self.values['frame_id'] or (f'{ns}/base_link' if ns else 'base_link')
        self._command_rx, self.command_timeouts, self._timed_out = None, 0, False
        self.command_lateness = deque(maxlen=2000)  # s the physics had run past an arrival
        self._command_ns = None
        self.u, self.commands, self.dropped, self.fault_stamp = (0.0, 0.0, 0.0), 0, 0, None
        self.pub_imu = self.create_publisher(Imu, 'imu', m.SENSOR_QOS)
        self.pub_att = self.create_publisher(Vector3Stamped, 'quad_plant_sim/attitude',
                                             m.RELIABLE_QOS)
        self.pub_dist = self.create_publisher(Vector3Stamped, 'quad_plant_sim/true_disturbance',
                                              m.RELIABLE_QOS)
        # Each command as flown: stamped with the instant it started to act on the plant.
        self.pub_applied = self.create_publisher(WrenchStamped, 'quad_plant_sim/applied_torque',
                                                 m.RELIABLE_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.pub_tf = self._tf_publisher()
        # The truth as serialized bytes (frames are read-only): a message object cost ~50 µs.
        applied = m.wrench_stamped(ClockMsg().clock, _NO_NOISE)
        applied.header.frame_id = self.frame
        self._applied = m.StampedWriter(applied, (3, 3))
        self._truth_writers = (
            m.StampedWriter(m.vector3_stamped(ClockMsg().clock, _NO_NOISE, self.frame), (0, 3)),
            None if self.pub_tf is None else m.TfWriter(self.values['world_frame_id'],
                                                        self.frame))
        self.create_subscription(WrenchStamped, 'torque_command', self._take_command,
                                 m.RELIABLE_QOS)
        self.create_service(Trigger, 'quad_plant_sim/inject_fault', self._inject)
        self.create_service(Trigger, 'quad_plant_sim/clear_fault', self._clear)
        self.create_service(SetBool, 'quad_plant_sim/enable_disturbance', self._enable)
        self.create_service(Trigger, 'quad_plant_sim/reset', self._reset)
        rate = self.values['physics_rate']
        self._truth_period = 1.0 / self.values['truth_rate']
        # Real time wakes once per Imu sample (an ideal Imu), or at physics_rate to deliver
        # late, jittered or bursty samples on time; each wake integrates to now.
        timing = self._timing()
        period = self.scenario.model.sample_period if self.paper else \
            1.0 / (timing.rate if timing.ideal else max(rate, timing.rate))
        self.lockstep = None
        if self.values['publish_clock'] and not self.paper:
            # The plant is the time source: /clock advances as fast as the controller answers.
            self.lockstep = Lockstep(round(self.scenario.model.sample_period * 1e9),
                                     round(1e9 / rate), self.values['lockstep_timeout'])
            self.pub_clock = self.create_publisher(ClockMsg, '/clock', 10)
            period = 5e-5
        self._reset(None, Trigger.Response())
        self.create_timer(1.0, self._on_diagnostics, clock=self._steady)
        on_timer = self.paper or self.lockstep is not None or \
            self.get_parameter('use_sim_time').value
        self._physics = start_loop(self, period, self._on_physics, self._lock,
                                   self._physics_failed, 'physics',
                                   clock=self._steady if on_timer else None)

    def _timing(self):
        v = self.values
        return TimingSpec(v['imu_rate'], v['imu_latency'], v['imu_jitter'], v['imu_drop'],
                          v['imu_burst'])

    def _physics_failed(self, exc):
        """Report the exception that stopped the physics loop (diagnostics: ERROR)."""
        if not self.context.ok():  # shut down under the thread (no destroy_node): not a fault
            return
        self.physics_error = f'{type(exc).__name__}: {exc}'
        self.get_logger().error(f'the physics stopped at t = {self.plant.time:.3f} s: '
                                f'{self.physics_error}')

    def truth(self):
        """
        Return the simulated vehicle now: ``(quaternion xyzw, body rates, ZYX Euler angles)``.

        Read under the physics lock, so the three belong to the same instant (the
        physics thread steps the plant between any two unlocked reads). Radians and
        rad/s, body frame FLU, world ENU (DESIGN.md section 6).
        """
        with self._lock:
            return truth(self.plant)

    def destroy_node(self):
        """Stop the physics thread, then destroy the node."""
        if self._physics is not None:
            self._physics.stop()
        return super().destroy_node()

    @staticmethod
    def _scenario(values):
        known = {k: v for k, v in values.items() if k in ALL_PARAMETERS}
        if values['mode'] == 'paper':
            known['plant'] = 'euler'
        elif known['plant'] == 'euler':
            raise ScenarioError("plant: euler is stepped per command: use mode: paper")
        return from_values({**known, 'duration': 0.0})

    def _tf_publisher(self):
        """Return the /tf publisher (world -> frame_id), or None without tf2_msgs."""
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:  # a venv of the PyPI wheels before tools/build_msgs.py ran
            self.get_logger().warn('tf2_msgs does not import: no /tf broadcast (build it into '
                                   'the venv with tools/build_msgs.py)')
            return None
        return self.create_publisher(TFMessage, '/tf', m.TF_QOS)

    def _disturbance(self):
        return build.disturbance(self.scenario.disturbance, self.plant.beta,
                                 self.scenario.fault.onset_time)

    def _stamp_ns(self, plant_time=None):
        """Return the ROS-clock stamp (ns) of a plant time (default: now)."""
        if plant_time is None:
            return self._ros_ns() if self.lockstep is None else self.lockstep.sim_ns
        if self.lockstep is not None:
            return self._sim_epoch_ns + int(round(plant_time * 1e9))
        return self._ros_ns() - int(round((self._now() - self._origin - plant_time) * 1e9))

    def _stamp(self, stamp_ns=None):
        msg = ClockMsg().clock
        msg.sec, msg.nanosec = divmod(self._stamp_ns() if stamp_ns is None else stamp_ns,
                                      10 ** 9)
        return msg

    def _diverge(self):
        """Report once that the vehicle left its bounds; publish nothing until a reset."""
        if not self.diverged:
            self.get_logger().error(f'the simulated vehicle diverged at t = '
                                    f'{self.plant.time:.3f} s: no imu published until '
                                    'quad_plant_sim/reset')
        self.diverged = True

    def _publish_imu(self, stamp_ns, q, body):
        if self.diverged:  # nothing to publish until quad_plant_sim/reset
            return
        if not all(math.isfinite(v) for v in (*q, *body)):
            return self._diverge()
        if self._imu is None:  # frame and covariances (from the noise) as configured now
            self._imu = m.ImuWriter(m.imu_message(
                ClockMsg().clock, (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0),
                self.scenario.noise_angle_std, self.scenario.noise_rate_std, self.frame))
        self.pub_imu.publish(self._imu.write(stamp_ns, q, body))

    def _publish_truth(self, stamp_ns=None):
        """Publish the true attitude, disturbance and /tf, stamped at the plant's own instant."""
        if self.diverged:
            return
        if stamp_ns is None:  # the state is the plant's at plant.time, not at the wall's now
            stamp_ns = self._stamp_ns(self.plant.time)
        try:
            q, _, attitude = truth(self.plant)
        except ValueError:  # math.sin(inf) in the Euler angles: the vehicle diverged
            return self._diverge()
        vec, tf = self._truth_writers
        self.pub_att.publish(vec.write(stamp_ns, attitude))
        self.pub_dist.publish(vec.write(stamp_ns, self.plant.last_disturbance[0].tolist()))
        if tf is not None:  # the true attitude, for Foxglove's 3D panel and RViz
            self.pub_tf.publish(tf.write(stamp_ns, q))

    def _publish_paper(self, stamp_ns):
        """Publish the paper plant's state (its Euler state, with the configured noise)."""
        if self.diverged:
            return
        try:
            q, body, attitude = truth(self.plant)
        except ValueError:  # math.sin(inf) in the Euler angles: the vehicle diverged
            return self._diverge()
        if self._noise.active:
            da, dr = (v[0].tolist() for v in self._noise.sample(self._paper_samples))
            q = quaternion_from_euler(*(attitude[j] + da[j] for j in range(3)))
            body = tuple(body[j] + dr[j] for j in range(3))
        self._paper_samples += 1
        self._publish_imu(stamp_ns, q, body)
        self._publish_truth(stamp_ns)

    def _deliver(self, plant_time):
        """Publish the Imu samples delivered by ``plant_time``, each stamped with its instant."""
        for instant, q, body in self.stream.due(plant_time):
            self._publish_imu(self._stamp_ns(instant), q, body)

    def _watch_fault(self):
        onset = getattr(self.plant.fault, 'onset', None)
        if self.fault_stamp is None and onset is not None and self.plant.time >= float(onset):
            stamp = self._stamp()
            self.fault_stamp = stamp.sec + 1e-9 * stamp.nanosec

    def _on_physics(self):
        if self.paper:  # heartbeat until commands flow; each command publishes its own state
            if self._now() - self._last_step > 2.0 * self.scenario.model.sample_period:
                self._publish_paper(self._stamp_ns())
            return
        now = self._now()
        if self.lockstep is not None:
            if not self.lockstep.may_step(now, self._command_ns):
                return
            self.lockstep.step(now)
            clock = ClockMsg()
            clock.clock = self._stamp()
            self.pub_clock.publish(clock)
            target = (self.lockstep.sim_ns - self._sim_epoch_ns) * 1e-9
        else:
            target = now - self._origin
            if target - self.plant.time > 0.05:  # a stall (a suspended process): no catch-up
                self._origin += target - self.plant.time - 0.05
                target = now - self._origin
        self._check_timeout(now)
        if not self.diverged:
            try:
                self.stream.advance_to(target, lambda _: self._watch_fault())
            except ValueError:  # a diverged Euler state (math.sin(inf)) in a sample
                self._diverge()
            if self.plant.out_of_bounds()[0]:
                self._diverge()
        self._deliver(target)
        if target >= self._next_truth:
            self._next_truth = target + self._truth_period
            self._publish_truth()

    def _check_timeout(self, now):
        """Zero the input once commands stopped for ``command_timeout``; say whether they did."""
        if self._command_rx is None or now - self._command_rx <= self.values['command_timeout']:
            return False
        if not self._timed_out:  # the controller went quiet: the dead-man's second half
            self._timed_out, self.command_timeouts = True, self.command_timeouts + 1
            self.get_logger().warn(f'no torque_command for {self.values["command_timeout"]:g}'
                                   ' s: input zeroed')
            if self.stream is not None:
                self.stream.hold((0.0, 0.0, 0.0))
        self.u = (0.0, 0.0, 0.0)
        return True

    @locked
    def _on_command(self, msg):
        torque = m.wrench_torque(msg)
        try:
            u = self.plant.model.command_from_torque(torque)
            if not all(abs(v) < 1e12 for v in u):
                raise ValueError(torque)
        except (ValueError, TypeError):
            self.dropped += 1
            return
        self.u, self.commands = u, self.commands + 1
        self._command_rx, self._timed_out = self._now(), False
        self._command_ns = m.stamp_nanoseconds(msg.header.stamp)
        if self.stream is not None and self.lockstep is None:  # acting late: by how much
            self.command_lateness.append(max(0.0, self.plant.time -
                                             (self._command_rx - self._origin)))
        if self.paper:
            self.plant.advance(u)
            self._last_step = self._now()
            self._watch_fault()
            # The state after one step of the paper's model stands for the next tick.
            period_ns = int(round(self.plant.model.sample_period * 1e9))
            self._publish_paper(self._command_ns + period_ns)
        elif self.lockstep is not None:
            return self._fly(self.plant.time, u, torque)
        else:  # from the instant it arrived, on the plant's time
            return self._fly(self._command_rx - self._origin, u, torque)

    def _fly(self, at, u, torque):
        """Fly ``u`` from plant time ``at`` (now, if past); return it as applied (bytes)."""
        acts = self.stream.command(at, u)  # the step boundary it acts from
        return self._applied.write(self._stamp_ns(acts), torque)

    def _take_command(self, msg):
        """Fly a command, then publish it as applied, outside the physics lock."""
        applied = self._on_command(msg)
        if applied is not None:
            self.pub_applied.publish(applied)

    @locked
    def _inject(self, request, response):
        try:
            spec = self._scenario(read(self, PLANT_PARAMETERS)).fault
        except DtdoError as exc:
            response.success, response.message = False, f'fault not injected: {exc}'
            return response
        if spec.type == 'none':
            response.success, response.message = False, 'fault.type is none: nothing to inject'
            return response
        spec = replace(spec, onset_time=self.plant.time)  # the configured fault, from now
        self.plant.fault = build.fault(spec, self.plant.model.sample_period if self.paper
                                       else None)
        self.fault_stamp = None
        self._watch_fault()
        response.success = True
        response.message = (f'{spec.type} fault {list(spec.magnitude)} at '
                            f't = {self.plant.time:.3f} s')
        return response

    @locked
    def _clear(self, request, response):
        self.plant.fault, self.fault_stamp = NoFault(), None
        response.success, response.message = True, 'fault cleared'
        return response

    @locked
    def _enable(self, request, response):
        self.plant.disturbance = self._disturbance() if request.data else NoDisturbance()
        response.success = True
        response.message = 'disturbance ' + ('enabled' if request.data else 'disabled')
        return response

    @locked
    def _reset(self, request, response):
        self.plant.reset(self.scenario.initial)
        self.plant.disturbance = self._disturbance()
        self.plant.fault = build.fault(self.scenario.fault,
                                       self.plant.model.sample_period if self.paper else None)
        self.u, self.fault_stamp, self._last_step = (0.0, 0.0, 0.0), None, self._now()
        self.diverged = False
        self._origin = self._now()  # plant time 0 on the loop clock
        self._sim_epoch_ns = self._stamp_ns()  # and on the ROS clock (lockstep: sim time)
        self._next_truth = 0.0
        self._noise, self._paper_samples = build.noise(self.scenario), 0
        self.stream = None if self.paper else ImuStream(
            self.plant, self._timing(), self._noise, self.values['seed'])
        response.success, response.message = True, 'plant reset to its initial state, t = 0'
        return response

    @locked
    def _on_set_parameters(self, params):
        changes = changes_of(params, PLANT_PARAMETERS)
        try:
            scenario = self._scenario({**self.values, **changes})
        except DtdoError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        try:
            timing = TimingSpec(*(changes.get(k, self.values[k]) for k in _TIMING))
        except DtdoError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.values.update(changes)
        self.scenario = scenario
        self._imu = None  # rebuilt with the covariances of the noise now configured
        if any(n.startswith('disturbance.') for n in changes):
            self.plant.disturbance = self._disturbance()
        if self.stream is not None and (any(k in changes for k in _TIMING) or
                                        any(n.startswith('noise.') for n in changes)):
            old = self.stream  # the next samples on the new schedule, from now
            self.stream = ImuStream(self.plant, timing, build.noise(self.scenario),
                                    self.values['seed'])
            self.stream.hold(old.u)
        return SetParametersResult(successful=True)

    @locked
    def _on_diagnostics(self):
        fault = type(self.plant.fault).__name__
        values = {'mode': self.values['mode'], 'sim_time': f'{self.plant.time:.3f}',
                  'commands': self.commands, 'commands_dropped': self.dropped,
                  'command_timeouts': self.command_timeouts,
                  'fault': fault, 'fault.onset_stamp': self.fault_stamp or 'n/a',
                  'disturbance': type(self.plant.disturbance).__name__,
                  'plant': self.scenario.plant}
        if hasattr(self.plant, 'saturated'):  # rigid body: periods a rotor limit cut the moment
            values['rotor_saturations'] = int(self.plant.saturated[0])
        loop = self._physics
        if hasattr(loop, 'longest_step'):  # the physics thread's own perf counters
            values['physics_step_max_ms'] = f'{1e3 * loop.longest_step:.3f}'
            values['physics_wake_late_max_ms'] = f'{1e3 * loop.latest_wake:.3f}'
            values['physics_rebased'] = loop.rebased
        if self.command_lateness:  # commands the physics had already passed when taken
            late = sorted(self.command_lateness)
            values['command_late_p50_ms'] = f'{1e3 * late[len(late) // 2]:.3f}'
            values['command_late_max_ms'] = f'{1e3 * late[-1]:.3f}'
        self.pub_diag.publish(m.diagnostics(self.get_clock().now().to_msg(),
                                            f'{self.get_fully_qualified_name()}: plant',
                                            'ERROR' if self.diverged or self.physics_error else
                                            'WARN' if self._timed_out else 'OK',
                                            'diverged' if self.diverged else
                                            f'physics stopped: {self.physics_error}'
                                            if self.physics_error else
                                            'fault active' if self.fault_stamp else 'nominal',
                                            values))


def main(args=None):
    """Run ``quad_plant_sim`` until shut down."""
    run(PlantNode, args, name='quad_plant_sim')


if __name__ == '__main__':
    main()
