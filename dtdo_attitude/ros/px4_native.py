"""
PX4's own attitude and rate controllers on the bench's reference: the native anchor.

``dtdo bench px4`` flies the same vehicle, reference and fault twice: once with
``controller`` through ``px4_bridge`` (offboard ``thrust_and_torque``), once with
this pilot, which puts PX4 in offboard ``attitude`` mode so that PX4's
``mc_att_control`` and ``mc_rate_control`` fly it with the gains the SITL
airframe ships (``MC_ROLL_P``, ``MC_ROLLRATE_P/I/D/K``, ... as ``rc.mc_defaults``
and ``10040_sihsim_quadx`` leave them). Each step streams
``OffboardControlMode{attitude}`` and ``vehicle_attitude_setpoint_v1``: the
reference's rotation in PX4's frames, its yaw rate as PX4's feed-forward
(``yaw_sp_move_rate``) and the collective of the altitude hold the bridge flies
(:func:`~dtdo_attitude.core.px4.altitude_hold`, the bridge's default gains).
Commands (arm, offboard) go out as ``vehicle_command``; their acks are kept in
the words the bridge's services answer with.
"""

import math

from px4_msgs.msg import (OffboardControlMode, VehicleAttitudeSetpoint, VehicleCommand,
                          VehicleCommandAck, VehicleOdometry)

from .px4_bridge import ACK_RESULTS, COMMANDS, PX4_IN_QOS, PX4_OUT_QOS, vehicle_command
from ..core.px4 import altitude_hold, attitude_setpoint
from ..params.nodes import BRIDGE_PARAMETERS

HOLD = {p.name: p.default for p in BRIDGE_PARAMETERS
        if p.name.startswith('altitude_hold.') or p.name == 'hover_thrust'}


class NativePilot:
    """Publishers and subscriptions on ``node`` that let PX4's controllers fly a reference."""

    def __init__(self, node, prefix='/fmu'):
        self.node, self.odom, self.z0, self.answers = node, None, None, {}
        pub = node.create_publisher
        self.pub_mode = pub(OffboardControlMode, f'{prefix}/in/offboard_control_mode',
                            PX4_IN_QOS)
        self.pub_sp = pub(VehicleAttitudeSetpoint, f'{prefix}/in/vehicle_attitude_setpoint_v1',
                          PX4_IN_QOS)
        self.pub_cmd = pub(VehicleCommand, f'{prefix}/in/vehicle_command', PX4_IN_QOS)
        node.create_subscription(VehicleOdometry, f'{prefix}/out/vehicle_odometry',
                                 self._on_odometry, PX4_OUT_QOS)
        node.create_subscription(VehicleCommandAck, f'{prefix}/out/vehicle_command_ack_v1',
                                 self._on_ack, PX4_OUT_QOS)
        self._sent = {}

    def _us(self):
        return self.node.get_clock().now().nanoseconds // 1000

    def _on_odometry(self, msg):
        self.odom = msg
        if self.z0 is None and math.isfinite(msg.position[2]):
            self.z0 = float(msg.position[2])

    def _on_ack(self, msg):
        for name, cmd in self._sent.items():
            if cmd == int(msg.command) and name not in self.answers:
                self.answers[name] = f'{name}: {ACK_RESULTS.get(msg.result, msg.result)}'

    def collective(self):
        """Return the normalized collective: the altitude hold once odometry has come."""
        o, h = self.odom, HOLD
        if o is None or self.z0 is None:
            return h['hover_thrust']
        return altitude_hold(-(o.position[2] - self.z0), -o.velocity[2],
                             h['altitude_hold.target'], h['hover_thrust'],
                             h['altitude_hold.kp'], h['altitude_hold.kd'])

    def step(self, angles, yaw_rate=0.0):
        """Stream the heartbeat and the setpoint of ``angles`` (rad, ZYX, ENU / FLU)."""
        us = self._us()
        self.pub_mode.publish(OffboardControlMode(timestamp=us, attitude=True))
        self.pub_sp.publish(VehicleAttitudeSetpoint(
            timestamp=us, q_d=[float(v) for v in attitude_setpoint(angles)],
            yaw_sp_move_rate=-float(yaw_rate),  # ENU yaw is NED yaw negated
            thrust_body=[0.0, 0.0, -self.collective()]))

    def command(self, name):
        """Send PX4 command ``name`` (arm, disarm, offboard); its ack goes to answers."""
        self._sent[name] = COMMANDS[name][0]
        self.pub_cmd.publish(vehicle_command(name, self._us()))


__all__ = ['NativePilot']
