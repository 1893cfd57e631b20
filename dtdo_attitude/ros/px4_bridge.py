"""
Node ``px4_bridge``: a PX4 autopilot over uXRCE-DDS as the controller's plant (offboard torque).

In: PX4's ``vehicle_odometry`` (NED / FRD) becomes ``imu`` (ENU / FLU, REP-103),
stamped with PX4's ``timestamp_sample`` on the ROS clock
(:class:`~dtdo_attitude.core.px4.ClockMap`);
``vehicle_status_v2`` goes to ``/diagnostics``. Out: ``torque_command`` (N m,
FLU) becomes the normalized FRD ``vehicle_torque_setpoint`` PX4's allocation
turns back into that moment (:class:`~dtdo_attitude.core.px4.TorqueNormalizer`);
``thrust_command`` (std_msgs/Float64, normalized collective), ``hover_thrust``
or ``altitude_hold`` gives ``vehicle_thrust_setpoint``; ``OffboardControlMode
{thrust_and_torque}`` streams at ``offboard_rate`` while the torque is fresh.
A stale or non-finite torque is never forwarded: after ``command_timeout`` the
heartbeat stops, PX4's own failsafe takes over (``COM_OF_LOSS_T``), and the
bridge says so. Services ``px4_bridge/arm``, ``disarm`` and ``offboard``
(std_srvs/Trigger) send a VehicleCommand and answer with PX4's ack; they live on
a helper node (``px4_bridge_commands``) spun on a thread of its own, so a call
waiting for the ack never holds the data path, which one EventsExecutor runs (a
MultiThreadedExecutor of three threads took 67% of a core for 100 Hz odometry
and torques on SITL).
"""

import math
import threading

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from px4_msgs.msg import (OffboardControlMode, VehicleCommand, VehicleCommandAck,
                          VehicleOdometry, VehicleStatus, VehicleThrustSetpoint,
                          VehicleTorqueSetpoint)
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from . import messages as m
from .params import declare
from .spinning import run
from ..core.px4 import (ClockMap, RotorSet, TorqueNormalizer, altitude_hold, frd_flu,
                        ned_frd_to_enu_flu)
from ..params.nodes import BRIDGE_PARAMETERS

# PX4's publishers are best effort (transient local); its subscribers best effort.
PX4_OUT_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE,
                         history=HistoryPolicy.KEEP_LAST, depth=10)
PX4_IN_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE,
                        history=HistoryPolicy.KEEP_LAST, depth=1)
COMMANDS = {'arm': (VehicleCommand.VEHICLE_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
            'disarm': (VehicleCommand.VEHICLE_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0),
            'offboard': (VehicleCommand.VEHICLE_CMD_DO_SET_MODE, 1.0, 6.0)}
ACK_RESULTS = {0: 'accepted', 1: 'temporarily rejected', 2: 'denied', 3: 'unsupported',
               4: 'failed', 5: 'in progress', 6: 'cancelled'}


def vehicle_command(name, timestamp_us):
    """Return the VehicleCommand of ``name`` (a key of ``COMMANDS``), from outside PX4."""
    cmd, p1, p2 = COMMANDS[name]
    return VehicleCommand(timestamp=timestamp_us, command=cmd, param1=p1, param2=p2,
                          target_system=1, target_component=1, source_system=1,
                          source_component=1, from_external=True)


def normalizer(values):
    """Return the :class:`TorqueNormalizer` of the bridge's ``allocation.*`` and ``vehicle.*``."""
    t, q = values['vehicle.thrust_max'], values['vehicle.moment_max']
    km = tuple(math.copysign(q / t, k) for k in values['allocation.km'])
    return TorqueNormalizer(
        RotorSet(values['allocation.px'], values['allocation.py'], values['allocation.km'],
                 values['allocation.ct']),
        RotorSet(values['vehicle.px'], values['vehicle.py'], km, (t,) * len(km)))


class Px4Bridge(Node):
    """Convert between PX4's topics and the controller's (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('px4_bridge', **kwargs)
        self.values = v = declare(self, BRIDGE_PARAMETERS, read_only=tuple(
            p.name for p in BRIDGE_PARAMETERS))
        self.normalizer = normalizer(v)
        self.clock = ClockMap()
        self._lock = threading.Lock()
        self.torque_rx = self.thrust = self.odom = self.status = None
        self.z0, self.heartbeat, self.forwarded, self.refused = None, False, 0, {}
        self.first_beat, self.fault_on = None, False
        self._acks, self._ack_event = {}, threading.Condition()
        pre = v['px4_prefix'].rstrip('/')
        pub = self.create_publisher
        self.pub_imu = pub(Imu, 'imu', m.SENSOR_QOS)
        self.pub_diag = pub(DiagnosticArray, '/diagnostics', 10)
        self.pub_mode = pub(OffboardControlMode, f'{pre}/in/offboard_control_mode', PX4_IN_QOS)
        self.pub_torque = pub(VehicleTorqueSetpoint, f'{pre}/in/vehicle_torque_setpoint',
                              PX4_IN_QOS)
        self.pub_thrust = pub(VehicleThrustSetpoint, f'{pre}/in/vehicle_thrust_setpoint',
                              PX4_IN_QOS)
        self.pub_cmd = pub(VehicleCommand, f'{pre}/in/vehicle_command', PX4_IN_QOS)
        sub = self.create_subscription
        sub(VehicleOdometry, f'{pre}/out/vehicle_odometry', self._on_odometry, PX4_OUT_QOS)
        sub(VehicleStatus, f'{pre}/out/vehicle_status_v2', self._on_status, PX4_OUT_QOS)
        sub(VehicleCommandAck, f'{pre}/out/vehicle_command_ack_v1', self._on_ack, PX4_OUT_QOS)
        sub(WrenchStamped, 'torque_command', self._on_torque, m.RELIABLE_QOS)
        sub(Float64, 'thrust_command', self._on_thrust, m.RELIABLE_QOS)
        self.create_timer(1.0 / v['offboard_rate'], self._on_heartbeat)
        self.create_timer(1.0, self._on_diagnostics)
        self._start_commands()

    # The services: a node and a thread of their own ------------------------------------
    def _start_commands(self):
        helper = Node('px4_bridge_commands', context=self.context,
                      namespace=self.get_namespace())
        for name in COMMANDS:
            helper.create_service(Trigger, f'px4_bridge/{name}',
                                  lambda req, res, n=name: self._command(n, res))
        self._helper, self._closing = helper, threading.Event()
        self._helper_executor = SingleThreadedExecutor(context=self.context)
        self._helper_executor.add_node(helper)
        self._helper_thread = threading.Thread(target=self._spin_commands, daemon=True,
                                               name='px4_bridge_commands')
        self._helper_thread.start()

    def _spin_commands(self):
        while not self._closing.is_set() and self.context.ok():
            self._helper_executor.spin_once(timeout_sec=0.1)

    def destroy_node(self):
        """Stop the services' thread, then destroy both nodes."""
        self._closing.set()
        self._helper_thread.join(timeout=2.0)
        self._helper_executor.shutdown()
        self._helper.destroy_node()
        return super().destroy_node()

    def _now_ns(self):
        return self.get_clock().now().nanoseconds

    def _px4_us(self):
        return self._now_ns() // 1000

    # PX4 -> ROS ---------------------------------------------------------------------
    def _on_odometry(self, msg):
        with self._lock:
            self.clock.observe(msg.timestamp_sample, self._now_ns())
            self.odom = msg
            if self.z0 is None and math.isfinite(msg.position[2]):
                self.z0 = float(msg.position[2])
        q, w = tuple(msg.q), tuple(msg.angular_velocity)
        if not all(math.isfinite(x) for x in q + w):
            self._refuse('odometry_non_finite')
            return
        sec, nanosec = divmod(self.clock.to_local_ns(msg.timestamp_sample), 10 ** 9)
        stamp = TimeMsg(sec=sec, nanosec=nanosec)
        self.pub_imu.publish(m.imu_message(stamp, ned_frd_to_enu_flu(q), frd_flu(w)))

    def _on_status(self, msg):
        self.status = msg

    def _on_ack(self, msg):
        with self._ack_event:
            self._acks[int(msg.command)] = int(msg.result)
            self._ack_event.notify_all()

    # ROS -> PX4 ---------------------------------------------------------------------
    def _on_torque(self, msg):
        torque = m.wrench_torque(msg)
        if not all(math.isfinite(x) for x in torque):
            self._refuse('torque_non_finite')
            return
        thrust = self._thrust_frd()
        tau = self.normalizer.normalize(frd_flu(self._with_fault(torque)), thrust)
        out = VehicleTorqueSetpoint(timestamp=self._px4_us())
        out.xyz = [max(-1.0, min(1.0, x)) for x in tau]
        with self._lock:
            self.torque_rx = self._now_ns()
        self.pub_torque.publish(out)
        self.forwarded += 1

    def _with_fault(self, torque):
        """Add ``fault.moment`` from ``fault.onset_time`` s after the first heartbeat on."""
        onset, first = self.values['fault.onset_time'], self.first_beat
        if onset < 0.0 or first is None or (self._now_ns() - first) * 1e-9 < onset:
            return torque
        if not self.fault_on:
            self.fault_on = True
            self.get_logger().warn(f'fault on: {list(self.values["fault.moment"])} N m added')
        return tuple(t + f for t, f in zip(torque, self.values['fault.moment']))

    def _on_thrust(self, msg):
        if not (math.isfinite(msg.data) and 0.0 <= msg.data <= 1.0):
            self._refuse('thrust_out_of_range')
            return
        self.thrust = float(msg.data)

    def _thrust_frd(self):
        """Return the normalized FRD thrust: thrust_command, altitude_hold or hover_thrust."""
        v, collective = self.values, self.thrust
        if collective is None and v['altitude_hold'] and self.odom is not None \
                and self.z0 is not None:
            o = self.odom
            return (0.0, 0.0, -altitude_hold(
                -(o.position[2] - self.z0), -o.velocity[2], v['altitude_hold.target'],
                v['hover_thrust'], v['altitude_hold.kp'], v['altitude_hold.kd']))
        if collective is None:
            collective = v['hover_thrust']
        return (0.0, 0.0, -min(0.95, max(0.0, collective)))

    def _fresh(self):
        rx = self.torque_rx
        return rx is not None and (self._now_ns() - rx) * 1e-9 <= self.values['command_timeout']

    def _on_heartbeat(self):
        fresh = self._fresh()
        if fresh != self.heartbeat:  # one call site per severity (rclpy caches it per line)
            if fresh:
                self.get_logger().info('torque commands fresh: offboard heartbeat on')
                if self.first_beat is None:
                    self.first_beat = self._now_ns()
            else:
                self.get_logger().warn(
                    f'no torque command for {self.values["command_timeout"]:g} s: offboard '
                    "heartbeat stopped, PX4's failsafe takes over")
            self.heartbeat = fresh
        if not fresh:
            return
        us = self._px4_us()
        self.pub_mode.publish(OffboardControlMode(timestamp=us, thrust_and_torque=True))
        self.pub_thrust.publish(VehicleThrustSetpoint(timestamp=us, xyz=list(self._thrust_frd())))

    def _command(self, name, response):
        """Send PX4 command ``name``; answer with its ack (or that none came)."""
        cmd = COMMANDS[name][0]
        with self._ack_event:
            self._acks.pop(cmd, None)
        self.pub_cmd.publish(vehicle_command(name, self._px4_us()))
        with self._ack_event:
            self._ack_event.wait_for(lambda: cmd in self._acks, self.values['ack_timeout'])
            result = self._acks.get(cmd)
        response.success = result == VehicleCommandAck.VEHICLE_CMD_RESULT_ACCEPTED
        response.message = (f'{name}: no vehicle_command_ack in {self.values["ack_timeout"]:g} s'
                            if result is None else
                            f'{name}: {ACK_RESULTS.get(result, f"result {result}")}')
        return response

    def _refuse(self, cause):
        self.refused[cause] = self.refused.get(cause, 0) + 1
        if self.refused[cause] == 1:
            self.get_logger().error(f'px4_bridge: {cause.replace("_", " ")}: not forwarded')

    def _on_diagnostics(self):
        s = self.status
        values = {'heartbeat': self.heartbeat, 'torques_forwarded': self.forwarded,
                  'fault_on': self.fault_on,
                  'clock_resets': self.clock.resets,
                  **{f'refused.{k}': n for k, n in self.refused.items()}}
        if s is not None:
            values.update({'armed': s.arming_state == VehicleStatus.ARMING_STATE_ARMED,
                           'nav_state': int(s.nav_state), 'failsafe': bool(s.failsafe)})
        level = 'OK' if self.heartbeat and not self.refused else 'WARN'
        self.pub_diag.publish(m.diagnostics(
            self.get_clock().now().to_msg(), f'{self.get_fully_qualified_name()}: px4',
            level, 'offboard heartbeat on' if self.heartbeat else 'offboard heartbeat off',
            values))


def main(args=None):
    """Run ``px4_bridge`` until shut down."""
    run(Px4Bridge, args, name='px4_bridge')


if __name__ == '__main__':
    main()
