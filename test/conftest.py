"""Shared fixtures: real rclpy over DDS in a private context and domain per test."""

import itertools
import os
import time

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('MPLBACKEND', 'Agg')
_DOMAINS = itertools.count(100 + (os.getpid() % 50) * 2)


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
