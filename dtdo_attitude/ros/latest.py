"""
A subscription no executor waits on: the loop that flies the samples takes them itself.

PX4's controllers read a gyro the uORB way, copying the latest sample when
they run. A ROS subscription instead wakes the executor for every message, and
a 10 kHz Imu flood then kept the executor's thread, and with it the GIL, busy
enough to make the 100 Hz tick late a few times a minute. :class:`LatestReader`
is a DDS reader of history depth N (keep last N) on the node's own handle, which
is why ``ros2 node info`` and the graph show it as the node's subscription,
remappings and namespace included. It is not registered with the node's
executor-facing list, so no callback ever runs for it: DDS's receive thread
stores the samples, overwriting the oldest, with no Python and no GIL. The tick
calls :meth:`LatestReader.take_all` for every sample since the last tick, at
most N of them whatever the rate: bounded work per tick.

This uses rclpy's pybind handle (``rclpy.impl.implementation_singleton``), the
same object ``Node.create_subscription`` builds, because rclpy has no public
"subscription without a callback".
"""

from dataclasses import dataclass

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.type_support import check_is_valid_msg_type

WINDOW = 32  # samples kept between ticks: 32 ms of a 1 kHz Imu, a tenth of a 10 kHz flood
LATEST_QOS = QoSProfile(depth=WINDOW, reliability=ReliabilityPolicy.BEST_EFFORT,
                        history=HistoryPolicy.KEEP_LAST)


@dataclass(frozen=True)
class Sample:
    """One serialized message taken from a :class:`LatestReader`."""

    data: bytes
    """The message, CDR-serialized (decode it with the message's own reader)."""
    received_ns: int
    """When DDS received it, system time (ns since the epoch)."""
    published: int
    """Messages the publisher sent since the sample taken before, this one included (>= 1)."""


class LatestReader:
    """
    Keep the newest ``qos.depth`` messages of ``topic``; :meth:`take_all` hands them over once.

    ``published`` in each :class:`Sample` comes from the publisher's sequence
    numbers, so the messages DDS overwrote before a take are counted without
    one callback each. With several publishers on one topic, or an rmw without
    sequence numbers, it counts each sample once.
    """

    def __init__(self, node, msg_type, topic, qos=LATEST_QOS):
        check_is_valid_msg_type(msg_type)  # loads the type support, as create_subscription
        self._type = msg_type
        with node.handle:
            self._handle = _rclpy.Subscription(node.handle, msg_type, topic,
                                               qos.get_c_qos_profile())
        self.topic = self._handle.get_topic_name()
        self._last_sequence = None

    def take(self):
        """Return the newest message not yet taken as a :class:`Sample`, or None."""
        with self._handle:
            got = self._handle.take_message(self._type, True)
        if got is None:
            return None
        data, info = got
        seq, last = info.get('publication_sequence_number'), self._last_sequence
        published = seq - last if seq is not None and last is not None and seq > last else 1
        self._last_sequence = seq
        return Sample(data, info['received_timestamp'], published)

    def take_all(self):
        """Return every message kept since the last take, oldest first (at most the depth)."""
        out = []
        while True:
            sample = self.take()
            if sample is None:
                return out
            out.append(sample)

    def publisher_count(self):
        """Return how many publishers this reader matched."""
        return self._handle.get_publisher_count()

    def destroy(self):
        """Destroy the DDS reader (before the node; idempotent)."""
        if self._handle is not None:
            self._handle.destroy_when_not_in_use()
            self._handle = None
