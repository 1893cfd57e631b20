"""
The native anchor's pilot over real DDS with the real px4_msgs types (ros/px4_native.py).

The test plays PX4's side: it reads the offboard heartbeat, the attitude setpoint
and the commands the pilot sends, and answers with odometry and acks, on the
topic names and QoS of PX4 main at 02e73e3b6f. The flight against PX4 SITL is
``dtdo bench px4`` (docs/px4.md).
"""

import pytest
from px4_msgs.msg import (OffboardControlMode, VehicleAttitudeSetpoint, VehicleCommand,
                          VehicleCommandAck, VehicleOdometry)
from scipy.spatial.transform import Rotation

from dtdo_attitude.core.px4 import enu_flu_to_ned_frd
from dtdo_attitude.ros.px4_bridge import PX4_IN_QOS, PX4_OUT_QOS
from dtdo_attitude.ros.px4_native import NativePilot


class Px4Side:
    """What PX4 reads from the pilot, and the odometry and acks it answers with."""

    def __init__(self, ros):
        self.node = ros.node('px4_side')
        self.modes, self.setpoints, self.commands = [], [], []
        sub = self.node.create_subscription
        sub(OffboardControlMode, '/fmu/in/offboard_control_mode', self.modes.append, PX4_IN_QOS)
        sub(VehicleAttitudeSetpoint, '/fmu/in/vehicle_attitude_setpoint_v1',
            self.setpoints.append, PX4_IN_QOS)
        sub(VehicleCommand, '/fmu/in/vehicle_command', self._on_command, PX4_IN_QOS)
        self.odom = self.node.create_publisher(VehicleOdometry, '/fmu/out/vehicle_odometry',
                                               PX4_OUT_QOS)
        self.ack = self.node.create_publisher(VehicleCommandAck,
                                              '/fmu/out/vehicle_command_ack_v1', PX4_OUT_QOS)

    def _on_command(self, msg):
        self.commands.append(msg)
        result = (VehicleCommandAck.VEHICLE_CMD_RESULT_ACCEPTED if msg.param1 == 1.0
                  else VehicleCommandAck.VEHICLE_CMD_RESULT_DENIED)
        self.ack.publish(VehicleCommandAck(command=msg.command, result=result))

    def publish_odometry(self, down, down_rate):
        msg = VehicleOdometry(pose_frame=1)
        msg.q = [1.0, 0.0, 0.0, 0.0]
        msg.position = [0.0, 0.0, float(down)]
        msg.velocity = [0.0, 0.0, float(down_rate)]
        self.odom.publish(msg)


def test_the_pilot_streams_the_references_rotation_and_the_altitude_holds_thrust(ros):
    px4, node = Px4Side(ros), ros.node('px4_bench')
    pilot = NativePilot(node)
    assert ros.spin(10.0, until=lambda: px4.odom.get_subscription_count() > 0
                    and node.count_subscribers('/fmu/in/vehicle_attitude_setpoint_v1') > 0)
    px4.publish_odometry(-5.0, 0.0)             # the start: 5 m above the NED origin
    assert ros.spin(5.0, until=lambda: pilot.z0 is not None)
    px4.publish_odometry(-6.0, -0.5)            # 1 m up, climbing at 0.5 m/s
    assert ros.spin(5.0, until=lambda: pilot.odom is not None
                    and pilot.odom.position[2] == -6.0)
    angles, yaw_rate = (0.1, -0.2, 1.0), 0.3
    for _ in range(20):
        pilot.step(angles, yaw_rate)
        ros.spin(0.01)
    assert ros.spin(5.0, until=lambda: px4.setpoints and px4.modes)
    mode, sp = px4.modes[-1], px4.setpoints[-1]
    assert mode.attitude and not mode.thrust_and_torque and not mode.body_rate
    w, x, y, z = (float(v) for v in sp.q_d)
    r_enu_flu = Rotation.from_euler('ZYX', angles[::-1])
    want = enu_flu_to_ned_frd(r_enu_flu.as_quat())
    assert abs(sum(a * b for a, b in zip((w, x, y, z), want))) == pytest.approx(1.0, abs=1e-6)
    assert sp.yaw_sp_move_rate == pytest.approx(-yaw_rate, abs=1e-6)  # NED yaw turns the other way
    # 0.5 hover + 0.1 per m of the 1 m still to climb - 0.15 per m/s of the 0.5 m/s climb
    assert list(sp.thrust_body) == pytest.approx([0.0, 0.0, -(0.5 + 0.1 - 0.075)], abs=1e-6)


def test_commands_go_out_as_vehicle_commands_and_their_acks_come_back_as_words(ros):
    px4, node = Px4Side(ros), ros.node('px4_bench')
    pilot = NativePilot(node)
    assert ros.spin(10.0, until=lambda: px4.ack.get_subscription_count() > 0
                    and node.count_subscribers('/fmu/in/vehicle_command') > 0)
    pilot.command('arm')
    assert ros.spin(5.0, until=lambda: 'arm' in pilot.answers)
    pilot.command('disarm')
    assert ros.spin(5.0, until=lambda: 'disarm' in pilot.answers)
    assert pilot.answers == {'arm': 'arm: accepted', 'disarm': 'disarm: denied'}
    arm = px4.commands[0]
    assert (arm.command, arm.param1) == (VehicleCommand.VEHICLE_CMD_COMPONENT_ARM_DISARM, 1.0)
    assert arm.from_external and arm.target_system == 1
