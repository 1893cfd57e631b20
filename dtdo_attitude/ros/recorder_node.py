"""
Node ``mcap_recorder``: record topics to a rosbag2-compatible MCAP bag directory.

Each topic is subscribed raw (the CDR bytes rclpy receives are what
``serialize_message`` produces) with its own QoS; log_time is the receive time
and publish_time the header stamp. Callbacks only queue the bytes; a writer
thread writes them and closes a chunk every ``flush_period``, so compression
and file I/O never stall the executor (or a controller sharing the process).
Per topic, received == written is checked and reported at close;
SIGINT/SIGTERM close the file with its summary.

``topics`` lists the topics to record: the contract's by default (their types
and QoS are known), any other name (its type is resolved from the ROS graph
once a publisher appears, and its QoS follows the publishers': best effort if
any is), or ``all`` for every topic discovered, as ``ros2 bag record --all``.
Discovery runs once a second; a type whose Python package is not installed is
reported once and skipped. Every node's parameters are snapshotted into
``/parameter_events`` as it appears (:mod:`.param_snapshot`), so a node started
before the recorder is recorded with its parameters too.
"""

import importlib
import os
import queue
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from . import messages as m
from .param_snapshot import ParameterSnapshots
from .spinning import run
from .params import declare
from ..bags.mcap_io import BagWriter, QosSpec
from ..core.exceptions import BagError
from ..params.nodes import RECORDER_PARAMETERS

TOPIC_TYPES = {  # relative name -> (type, QoS) of params.nodes.CONTRACT_TOPICS
    'imu': ('sensor_msgs/msg/Imu', m.SENSOR_QOS),
    'attitude_reference': ('geometry_msgs/msg/Vector3Stamped', m.RELIABLE_QOS),
    'torque_command': ('geometry_msgs/msg/WrenchStamped', m.RELIABLE_QOS),
    'dtdo_controller/disturbance_estimate': ('geometry_msgs/msg/Vector3Stamped', m.RELIABLE_QOS),
    'dtdo_controller/tracking_error': ('geometry_msgs/msg/Vector3Stamped', m.RELIABLE_QOS),
    'dtdo_controller/loop_inputs': ('std_msgs/msg/Int64MultiArray', m.RELIABLE_QOS),
    'dtdo_controller/sysid_excitation': ('geometry_msgs/msg/Vector3Stamped', m.RELIABLE_QOS),
    'quad_plant_sim/true_disturbance': ('geometry_msgs/msg/Vector3Stamped', m.RELIABLE_QOS),
    'quad_plant_sim/attitude': ('geometry_msgs/msg/Vector3Stamped', m.RELIABLE_QOS),
    'quad_plant_sim/applied_torque': ('geometry_msgs/msg/WrenchStamped', m.RELIABLE_QOS),
    '/diagnostics': ('diagnostic_msgs/msg/DiagnosticArray', 10),
    '/parameter_events': ('rcl_interfaces/msg/ParameterEvent', 10),
    '/tf': ('tf2_msgs/msg/TFMessage', m.TF_QOS),  # skipped, with an error, without tf2_msgs
}


def _qos_spec(qos):
    if isinstance(qos, int):
        return QosSpec(depth=qos)
    return QosSpec('keep_last', qos.depth, qos.reliability.name.lower(),
                   qos.durability.name.lower())


def _msg_class(type_name):
    pkg, _, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


class RecorderNode(Node):
    """Record the configured topics until shut down; :meth:`close` finishes the bag."""

    def __init__(self, **kwargs):
        super().__init__('mcap_recorder', **kwargs)
        self.opts = declare(self, RECORDER_PARAMETERS,
                            read_only=[p.name for p in RECORDER_PARAMETERS])
        vehicle = self.get_namespace().strip('/').replace('/', '_')  # one bag per vehicle
        out = self.opts['output'] or os.path.join(
            'bags', time.strftime(f'dtdo_{vehicle + "_" if vehicle else ""}%Y%m%d_%H%M%S',
                                  time.localtime()))
        self.error, self.writer, self.received = None, None, {}
        try:
            custom = {'scenario': self.opts['scenario']} if self.opts['scenario'] else None
            self.writer = BagWriter(out, self.opts['chunk_size'], self.opts['compression'],
                                    custom)
        except (OSError, BagError) as exc:
            self.error = f'not recording: cannot create bag {os.path.abspath(out)}: {exc}'
            self.get_logger().error(self.error)
        self._queue, self.unwritable = queue.SimpleQueue(), {}
        self._all, self._discovered, self._skipped = False, set(), set()
        for name in (t.strip() for t in self.opts['topics'].split(',') if t.strip()):
            if name == 'all':
                self._all = True
            elif name in TOPIC_TYPES:
                type_name, qos = TOPIC_TYPES[name]
                self._record(self.resolve_topic_name(name), type_name, qos)
            else:  # type and QoS from the graph, once a publisher appears
                self._discovered.add(self.resolve_topic_name(name))
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._thread = threading.Thread(target=self._drain, name='mcap_writer', daemon=True)
        self._thread.start()
        self.create_timer(1.0, self._report, clock=self._steady)
        if self._all or self._discovered:
            self._discover()
            self.create_timer(1.0, self._discover, clock=self._steady)
        if '/parameter_events' in self.received:  # parameters declared before we matched
            snapshots = ParameterSnapshots(self, lambda event: self._on_message(
                '/parameter_events', serialize_message(event)))
            self.create_timer(0.2, snapshots.poll, clock=self._steady)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        if self.writer is not None:
            self.get_logger().info(f'recording {len(self.received)} topics to '
                                   f'{self.writer.directory}')

    def _record(self, topic, type_name, qos):
        """Register ``topic`` in the bag (through the writer thread) and subscribe it raw."""
        try:
            cls = _msg_class(type_name)
        except (ImportError, AttributeError, ValueError) as exc:
            if topic not in self._skipped:
                self._skipped.add(topic)
                self.get_logger().error(f'topic {topic!r}: type {type_name!r} is not '
                                        f'installed here ({exc}); skipped')
            return
        self.received[topic] = 0
        self._queue.put(('add', topic, type_name, _qos_spec(qos)))  # before its messages
        # The bag names the topic's QoS; the recorder's own queue is deeper: a burst of Imu
        # samples (a late wake of the plant) must not lose what the controller took.
        # So must a node's start, which declares its parameters in one burst of events.
        deep = QoSProfile(depth=max(qos.depth, 200), reliability=qos.reliability,
                          durability=qos.durability, history=HistoryPolicy.KEEP_LAST) \
            if isinstance(qos, QoSProfile) else QoSProfile(depth=max(int(qos), 1000))
        self.create_subscription(cls, topic,
                                 lambda data, topic=topic: self._on_message(topic, data),
                                 deep, raw=True)

    def _discover(self):
        """Subscribe the wanted topics that have appeared in the graph since the last look."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.received or topic in self._skipped or not types:
                continue
            if not (self._all or topic in self._discovered):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # only a subscriber so far: nothing to record, and no QoS to match
            best_effort = any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
                              for i in infos)
            qos = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.BEST_EFFORT if best_effort
                             else ReliabilityPolicy.RELIABLE)
            self._record(topic, types[0], qos)
            self.get_logger().info(f'recording {topic} ({types[0]})')

    def _on_message(self, topic, data):
        self.received[topic] += 1
        self._queue.put((topic, data, self.get_clock().now().nanoseconds))

    def _drain(self):
        """Writer thread: write queued messages; flush every flush_period."""
        period = self.opts['flush_period']
        next_flush = time.monotonic() + period
        while True:
            try:
                item = self._queue.get(timeout=max(0.0, next_flush - time.monotonic()))
            except queue.Empty:
                item = ()
            if item is None:
                return
            ok = self.error is None and self.writer is not None
            if item and item[0] == 'add':
                if self.writer is not None:
                    try:
                        self.writer.add_topic(*item[1:])
                    except Exception as exc:  # noqa: B902 - a type without its definition
                        self._refuse(item[1], exc)
                continue
            if item and ok:
                try:
                    self.writer.write(*item)
                except OSError as exc:
                    self._fail(exc)
                except Exception as exc:  # noqa: B902 - one bad message never ends the bag
                    self._refuse(item[0], exc)
            if time.monotonic() >= next_flush:
                next_flush = time.monotonic() + period
                if ok:
                    try:
                        self.writer.flush()
                    except OSError as exc:
                        self._fail(exc)

    def _refuse(self, topic, exc):
        """Count a message the writer could not write; say so once per topic."""
        self.unwritable[topic] = self.unwritable.get(topic, 0) + 1
        if self.unwritable[topic] == 1:
            self.get_logger().error(f'{topic}: a message could not be written '
                                    f'({type(exc).__name__}: {exc}); skipped, counted as lost')

    def _fail(self, exc):
        self.error = f'recording stopped: cannot write {self.writer.path}: {exc}'
        self.get_logger().error(self.error)  # once: later writes are skipped, and counted

    def _written(self, topic):
        if self.writer is None:
            return 0
        entry = self.writer.topics.get(topic)  # None until the writer thread registered it
        return 0 if entry is None else entry.written

    def _report(self):
        lost = {t: n - self._written(t) for t, n in self.received.items()
                if n != self._written(t)}
        self.pub_diag.publish(m.diagnostics(
            self.get_clock().now().to_msg(), 'mcap_recorder: bag',
            'ERROR' if self.error or lost else 'OK', self.error or self.writer.directory,
            {'messages_written': sum(self._written(t) for t in self.received),
             **{f'lost{t}': n for t, n in lost.items()}}))

    def close(self):
        """Finish the bag; return ``{topic: (received, written)}`` and log it."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        if self.error is None and self.writer is not None:
            try:
                self.writer.close()
            except OSError as exc:
                self._fail(exc)
        counts = {t: (n, self._written(t)) for t, n in self.received.items()}
        lost = sum(r - w for r, w in counts.values())
        where = self.writer.directory if self.writer is not None else '(none)'
        self.get_logger().info(
            f'bag {where}: {sum(w for _, w in counts.values())} messages '
            f'written, {lost} lost; ' + ', '.join(f'{t} {w}/{r}' for t, (r, w) in counts.items()))
        return counts


def main(args=None):
    """Run ``mcap_recorder`` until SIGINT/SIGTERM, then close the bag cleanly."""
    run(RecorderNode, args, on_exit=lambda node: node.close(), name='recorder')


if __name__ == '__main__':
    main()
