"""Shared fixtures: real rclpy over DDS in a private context and domain per test."""

import itertools
import os
import time

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('MPLBACKEND', 'Agg')
_DOMAINS = itertools.count(100 + (os.getpid() % 50) * 2)


class Feeder:
    """
    Publish a fixed Imu at 500 Hz and a reference at 100 Hz; record the torque commands.

    Switches: ``imu_on`` (stop the Imu), ``frozen`` (send the same sample, stamp and
    all, again), ``rates`` (the body rates every sample carries), ``bad`` (a function
    that corrupts the next sample; the ones after it are good) and ``ref_offset_ns``
    (shift the reference stamps).
    """

    def __init__(self, ros, attitude=(0.05, -0.02, 0.01), ref_offset_ns=0):
        from geometry_msgs.msg import Vector3Stamped, WrenchStamped
        from sensor_msgs.msg import Imu

        from dtdo_attitude.ros import messages as m

        self._m = m
        self.node = ros.node('feeder')
        self.pub_imu = self.node.create_publisher(Imu, 'imu', m.SENSOR_QOS)
        self.pub_ref = self.node.create_publisher(Vector3Stamped, 'attitude_reference',
                                                  m.RELIABLE_QOS)
        self.attitude, self.ref_offset_ns, self.rates = attitude, ref_offset_ns, (0.0, 0.0, 0.0)
        self.imu_on, self.frozen, self.bad = True, False, None
        self.msg, self.last_imu, self.torques = None, None, []
        self.node.create_subscription(WrenchStamped, 'torque_command', lambda msg:
                                      self.torques.append((time.monotonic(),
                                                           m.wrench_torque(msg))), 100)
        self.node.create_timer(0.002, self._imu)
        self.node.create_timer(0.01, self._ref)

    def flying(self):
        """Return whether the newest torque command received is not zero."""
        import numpy as np

        return bool(self.torques) and bool(np.any(np.abs(self.torques[-1][1]) > 1e-6))

    def zeros_after(self, start):
        """Return the receive times of the zero torque commands after ``start`` (monotonic)."""
        return [t for t, tq in self.torques if t > start and tq == (0.0, 0.0, 0.0)]

    def _imu(self):
        if not self.imu_on:
            return
        if not self.frozen or self.msg is None:
            self.msg = self._m.euler_imu_message(self.node.get_clock().now().to_msg(),
                                                 self.attitude, self.rates)
            if self.bad is not None:
                self.bad(self.msg)
                self.bad = None
        self.pub_imu.publish(self.msg)
        self.last_imu = time.monotonic()

    def _ref(self):
        now = self.node.get_clock().now().nanoseconds + self.ref_offset_ns
        msg = self._m.vector3_stamped(self.node.get_clock().now().to_msg(), (0.0, 0.0, 0.0))
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(max(now, 0), 10 ** 9)
        self.pub_ref.publish(msg)


class RosHarness:
    """A private rclpy context with an EventsExecutor; nodes added are spun by ``spin``."""

    def __init__(self, args=None):
        import rclpy
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor

        self.rclpy = rclpy
        self.context = Context()
        self.domain = next(_DOMAINS) % 200 + 10
        rclpy.init(context=self.context, domain_id=self.domain, args=args)
        self.executor = EventsExecutor(context=self.context)
        self.nodes = []

    def add(self, node):
        """Spin ``node`` with the others; return it."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def node(self, name, **kwargs):
        """Create a plain helper node in this context."""
        return self.add(self.rclpy.create_node(name, context=self.context, **kwargs))

    def spin(self, seconds, until=None):
        """Spin for ``seconds`` or until ``until()`` is true; return whether it became true."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.005)
            if until is not None and until():
                return True
        return until() if until is not None else True

    def call(self, client, request, timeout=5.0):
        """Call a service and return its response (fails the test on timeout)."""
        assert client.wait_for_service(timeout_sec=timeout), client.srv_name
        future = client.call_async(request)
        assert self.spin(timeout, future.done), f'no response from {client.srv_name}'
        return future.result()

    def close(self):
        """Destroy nodes and shut the context down."""
        for n in self.nodes:
            self.executor.remove_node(n)
            n.destroy_node()
        self.executor.shutdown()
        self.rclpy.try_shutdown(context=self.context)


@pytest.fixture
def ros():
    """Yield a :class:`RosHarness`, torn down after the test."""
    h = RosHarness()
    try:
        yield h
    finally:
        h.close()


def pytest_configure(config):
    config.addinivalue_line('markers',
                            'dds: runs real DDS or a subprocess (not in make test-fast)')
    config.addinivalue_line('markers',
                            'slow: a whole flight or tuning run, seconds each (not in make '
                            'test-fast)')


def pytest_collection_modifyitems(config, items):
    """Mark the tests that need DDS or a subprocess: ``make test-fast`` leaves them out."""
    slow_modules = {}
    for item in items:
        path = str(item.fspath)
        if path not in slow_modules:
            text = open(path, encoding='utf-8').read()
            slow_modules[path] = any(w in text for w in ('subprocess', 'RosHarness', 'rclpy',
                                                         'ros_bench', 'soak'))
        if 'ros' in getattr(item, 'fixturenames', ()) or slow_modules[path]:
            item.add_marker(pytest.mark.dds)
            # The one rerun rule (no test carries its own). Real time on a shared machine: in
            # a fresh-clone run the hypervisor stole 37-50% of the two cores for minutes, and
            # seven real-time tests missed (a 1 kHz plant starved, a lockstep run at a third
            # of its pace). Each DDS test gets two reruns, each a new flight; a test that
            # fails three times fails the suite.
            item.add_marker(pytest.mark.flaky(reruns=2), append=False)
