"""
px4_bridge over real DDS with the real px4_msgs types: the bridge runs as its executable.

This test plays PX4's side of uXRCE-DDS (its topic names, QoS and message
types, at main 02e73e3b6f): it publishes odometry, status and acks, and reads
what the bridge sends. The end-to-end flight against PX4 SITL is ``docs/px4.md``.
"""

import math
import signal
import subprocess
import time

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from px4_msgs.msg import (OffboardControlMode, VehicleCommand, VehicleCommandAck,
                          VehicleOdometry, VehicleTorqueSetpoint)
from sensor_msgs.msg import Imu
from std_srvs.srv import Trigger

from dtdo_attitude.core.px4 import TorqueNormalizer, frd_flu, ned_frd_to_enu_flu
from dtdo_attitude.ros import messages as m
from dtdo_attitude.ros.entry import NODE_COMMAND
from dtdo_attitude.ros.px4_bridge import PX4_IN_QOS, PX4_OUT_QOS
from dtdo_attitude.ros.ros_bench import _env, popen

BOOT_NS = time.time_ns() - 100 * 10 ** 9  # PX4 booted 100 s ago: its stamps are us since then


def _bridge(ros, *args):
    return popen([*NODE_COMMAND, 'px4_bridge', '--ros-args', *args], env=_env(ros.domain),
                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _stop(proc):
    proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return proc.returncode, out


class FakePx4:
    """PX4's side of the topics: odometry out, setpoints and commands in, acks out."""

    def __init__(self, ros, acks=None):
        self.node = ros.node('px4_side')
        self.odom = self.node.create_publisher(VehicleOdometry, '/fmu/out/vehicle_odometry',
                                               PX4_OUT_QOS)
        self.ack = self.node.create_publisher(VehicleCommandAck,
                                              '/fmu/out/vehicle_command_ack_v1', PX4_OUT_QOS)
        self.torques, self.modes, self.commands, self.imu = [], [], [], []
        self.acks = acks or {}
        sub = self.node.create_subscription
        sub(VehicleTorqueSetpoint, '/fmu/in/vehicle_torque_setpoint',
            lambda msg: self.torques.append((time.monotonic(), tuple(msg.xyz))), PX4_IN_QOS)
        sub(OffboardControlMode, '/fmu/in/offboard_control_mode',
            lambda msg: self.modes.append((time.monotonic(), msg.thrust_and_torque)), PX4_IN_QOS)
        sub(VehicleCommand, '/fmu/in/vehicle_command', self._on_command, PX4_IN_QOS)
        sub(Imu, 'imu', lambda msg: self.imu.append((time.time_ns(), msg)), m.SENSOR_QOS)

    def _on_command(self, msg):
        self.commands.append(msg)
        key = (int(msg.command), float(msg.param1))
        if key in self.acks:
            self.ack.publish(VehicleCommandAck(command=msg.command, result=self.acks[key]))

    def publish_odometry(self, q_wxyz, rates_frd):
        now = time.time_ns()
        msg = VehicleOdometry(timestamp=(now - BOOT_NS) // 1000,
                              timestamp_sample=(now - BOOT_NS) // 1000, pose_frame=1)
        msg.q = [float(v) for v in q_wxyz]
        msg.angular_velocity = [float(v) for v in rates_frd]
        msg.position = [0.0, 0.0, -1.0]
        msg.velocity = [0.0, 0.0, 0.0]
        self.odom.publish(msg)
        return now


@pytest.mark.parametrize('q_wxyz', [(0.9, 0.1, -0.2, 0.3), (0.2, -0.7, 0.5, 0.4)])
def test_odometry_becomes_imu_in_enu_flu_stamped_at_the_sample_on_the_ros_clock(ros, q_wxyz):
    fake = FakePx4(ros)
    proc = _bridge(ros)
    try:
        assert ros.spin(15.0, until=lambda: fake.odom.get_subscription_count() > 0)
        q = np.array(q_wxyz) / np.linalg.norm(q_wxyz)
        sent = []
        for i in range(100):  # 1 s at 100 Hz; the yaw rate names the sample (best effort drops)
            sent.append(fake.publish_odometry(q, (0.3, -0.2, 0.1 + 1e-3 * i)))
            ros.spin(0.01)
        ros.spin(0.2)
        assert len(fake.imu) > 50  # 100 sent; best effort, the first before discovery
        _, msg = fake.imu[-1]
        o, w = msg.orientation, msg.angular_velocity
        got = (o.x, o.y, o.z, o.w)
        want = ned_frd_to_enu_flu(q.astype(np.float32))
        assert abs(np.dot(got, want)) == pytest.approx(1.0, abs=1e-6)
        last = int(round((-w.z - 0.1) / 1e-3))
        assert (w.x, w.y, w.z) == pytest.approx(frd_flu((0.3, -0.2, 0.1 + 1e-3 * last)),
                                                abs=1e-6)
        # Stamped with the measurement instant, late by the fastest crossing so far only.
        pairs = [(mm.header.stamp.sec * 10 ** 9 + mm.header.stamp.nanosec,
                  sent[int(round((-mm.angular_velocity.z - 0.1) / 1e-3))]) for _, mm in fake.imu]
        lags = np.array([got - want for got, want in pairs])[-40:]  # the last 0.4 s
        assert np.all(lags >= -1_000) and np.all(lags <= 5e6), lags
    finally:
        code, out = _stop(proc)
    assert code == 0, out


def test_a_fresh_torque_is_normalized_the_heartbeat_streams_and_stops_when_it_goes_stale(ros):
    fake = FakePx4(ros)
    pub = ros.node('controller_side').create_publisher(WrenchStamped, 'torque_command',
                                                       m.RELIABLE_QOS)
    proc = _bridge(ros, '-p', 'command_timeout:=0.1', '-p', 'offboard_rate:=20.0')
    torque = (0.1, -0.05, 0.02)
    try:
        assert ros.spin(15.0, until=lambda: pub.get_subscription_count() > 0
                        and fake.node.count_publishers('/fmu/in/vehicle_torque_setpoint') > 0)
        start, sent = time.monotonic(), 0
        while time.monotonic() - start < 1.5:
            pub.publish(m.wrench_stamped(ros.nodes[0].get_clock().now().to_msg(), torque))
            sent += 1
            ros.spin(0.01)
        last_torque = time.monotonic()
        ros.spin(1.0)
    finally:
        code, out = _stop(proc)
    assert code == 0, out
    want = TorqueNormalizer().normalize(frd_flu(torque), (0.0, 0.0, -0.5))
    # Each torque forwarded, seen through PX4's best-effort subscription played here (71% of
    # 133 arrived on an idle machine; the old "> 100" failed at 90 on a loaded one).
    assert len(fake.torques) >= 0.5 * sent and sent > 50, (len(fake.torques), sent)
    assert fake.torques[-1][1] == pytest.approx(want, abs=1e-6)
    beats = np.array([t for t, on in fake.modes if on])
    flying = beats[(beats > start + 0.5) & (beats < last_torque)]
    # PX4 needs 2 Hz; of the 20 configured, 17 and 9 in about 1 s were seen on a loaded
    # machine (its hypervisor stealing half the CPU): at least 5 Hz.
    assert len(flying) >= 5 * (last_torque - start - 0.5)
    assert beats.max() - last_torque < 0.1 + 0.05 + 0.1  # stopped within the timeout
    assert 'offboard heartbeat stopped' in out


def test_a_non_finite_torque_is_never_forwarded_and_the_bridge_keeps_running(ros):
    fake = FakePx4(ros)
    pub = ros.node('controller_side').create_publisher(WrenchStamped, 'torque_command',
                                                       m.RELIABLE_QOS)
    proc = _bridge(ros)
    try:
        assert ros.spin(15.0, until=lambda: pub.get_subscription_count() > 0
                        and fake.node.count_publishers('/fmu/in/vehicle_torque_setpoint') > 0)
        stamp = ros.nodes[0].get_clock().now().to_msg()
        for _ in range(5):
            pub.publish(m.wrench_stamped(stamp, (math.nan, 0.0, 0.0)))
            ros.spin(0.02)
        ros.spin(0.3)
        assert fake.torques == []
        pub.publish(m.wrench_stamped(stamp, (0.01, 0.0, 0.0)))
        assert ros.spin(2.0, until=lambda: len(fake.torques) == 1)
        assert all(math.isfinite(v) for v in fake.torques[0][1])
    finally:
        code, out = _stop(proc)
    assert code == 0 and out.count('torque non finite: not forwarded') == 1, out


def test_the_services_answer_with_px4s_ack_or_say_none_came(ros):
    arm = VehicleCommand.VEHICLE_CMD_COMPONENT_ARM_DISARM
    fake = FakePx4(ros, acks={(arm, 1.0): VehicleCommandAck.VEHICLE_CMD_RESULT_ACCEPTED,
                              (VehicleCommand.VEHICLE_CMD_DO_SET_MODE, 1.0):
                              VehicleCommandAck.VEHICLE_CMD_RESULT_DENIED})
    proc = _bridge(ros, '-p', 'ack_timeout:=2.0')
    client = {n: fake.node.create_client(Trigger, f'px4_bridge/{n}')
              for n in ('arm', 'offboard', 'disarm')}
    try:
        answers = {n: ros.call(c, Trigger.Request(), timeout=15.0) for n, c in client.items()}
    finally:
        code, out = _stop(proc)
    assert code == 0, out
    assert answers['arm'].success and answers['arm'].message == 'arm: accepted'
    assert not answers['offboard'].success and answers['offboard'].message == 'offboard: denied'
    assert not answers['disarm'].success
    assert answers['disarm'].message == 'disarm: no vehicle_command_ack in 2 s'
    sent = {(int(c.command), c.param1, c.param2) for c in fake.commands}
    assert {(arm, 1.0, 0.0), (arm, 0.0, 0.0),
            (VehicleCommand.VEHICLE_CMD_DO_SET_MODE, 1.0, 6.0)} <= sent
    assert all(c.target_system == 1 and c.from_external for c in fake.commands)


def test_a_bad_rotor_parameter_stops_the_bridge_in_one_line(ros):
    proc = _bridge(ros, '-p', 'allocation.ct:=[6.5, 6.5, 0.0, 6.5]')
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2, out
    assert out.strip().splitlines()[-1].startswith('px4_bridge: error: allocation.ct')
    assert 'Traceback' not in out


def test_a_moment_fault_is_added_from_its_onset_after_the_first_heartbeat(ros):
    fake = FakePx4(ros)
    pub = ros.node('controller_side').create_publisher(WrenchStamped, 'torque_command',
                                                       m.RELIABLE_QOS)
    proc = _bridge(ros, '-p', 'fault.moment:=[0.2, 0.0, -0.01]', '-p', 'fault.onset_time:=1.0')
    try:
        assert ros.spin(15.0, until=lambda: pub.get_subscription_count() > 0
                        and fake.node.count_publishers('/fmu/in/vehicle_torque_setpoint') > 0)
        start = time.monotonic()
        while time.monotonic() - start < 2.5:
            pub.publish(m.wrench_stamped(ros.nodes[0].get_clock().now().to_msg(), (0, 0, 0)))
            ros.spin(0.01)
        ros.spin(0.2)
    finally:
        code, out = _stop(proc)
    assert code == 0 and 'fault on' in out, out
    faulted = TorqueNormalizer().normalize(frd_flu((0.2, 0.0, -0.01)), (0.0, 0.0, -0.5))
    # The first 0.3 s of what reached PX4 (counted from what arrived: best-effort samples
    # sent before the two sides matched are lost on a loaded machine), within the second
    # after the first heartbeat in which no fault acts.
    first = fake.torques[0][0]
    early = [x for t, x in fake.torques if t < first + 0.3]
    assert early and all(x == pytest.approx((0.0, 0.0, 0.0), abs=1e-9) for x in early)
    assert fake.torques[-1][1] == pytest.approx(faulted, abs=1e-6)
