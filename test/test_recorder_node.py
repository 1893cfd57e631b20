"""Tests of ``mcap_recorder`` over real DDS, with SIGKILL/SIGTERM of a recorder process."""

import os
import random
import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu

from dtdo_attitude.bags.mcap_io import read_topics
from dtdo_attitude.ros import messages as m
from dtdo_attitude.ros.entry import NODE_COMMAND
from dtdo_attitude.ros.recorder_node import RecorderNode

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _publisher(ros, n_ref=50):
    node = ros.node('talker')
    pubs = {'imu': node.create_publisher(Imu, 'imu', m.SENSOR_QOS),
            'ref': node.create_publisher(Vector3Stamped, 'attitude_reference', m.RELIABLE_QOS),
            'tq': node.create_publisher(WrenchStamped, 'torque_command', m.RELIABLE_QOS)}
    return node, pubs


def test_recorded_topics_types_counts_and_fields_match_what_was_published(ros, tmp_path):
    from rosbags.highlevel import AnyReader
    rec = ros.add(RecorderNode(context=ros.context, parameter_overrides=[
        Parameter('output', value=str(tmp_path / 'bag'))]))
    node, pubs = _publisher(ros)
    assert ros.spin(15.0, until=lambda: all(p.get_subscription_count() for p in pubs.values()))
    sent = []
    for k in range(100):
        stamp = node.get_clock().now().to_msg()
        pubs['ref'].publish(m.vector3_stamped(stamp, (0.01 * k, -0.5, 1e-3 * k)))
        pubs['tq'].publish(m.wrench_stamped(stamp, (k, 2 * k, -k)))
        pubs['imu'].publish(m.euler_imu_message(stamp, (0.1, 0.2, 0.3), (k, 0, 0)))
        sent.append((m.stamp_nanoseconds(stamp), (0.01 * k, -0.5, 1e-3 * k)))
        ros.spin(0.005)
    ros.spin(10.0, until=lambda: rec.received.get('/attitude_reference') == 100 and
             rec.received.get('/torque_command') == 100 and rec.received.get('/imu', 0) >= 95)
    counts = rec.close()
    assert counts['/attitude_reference'] == (100, 100)
    assert counts['/torque_command'] == (100, 100)
    assert counts['/imu'][0] == counts['/imu'][1] >= 95  # best effort, on loopback
    with AnyReader([tmp_path / 'bag']) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        assert by_topic['/imu'].msgtype == 'sensor_msgs/msg/Imu'
        assert by_topic['/attitude_reference'].msgcount == 100
        refs = [(reader.deserialize(raw, c.msgtype), t) for c, t, raw in
                reader.messages(connections=[by_topic['/attitude_reference']])]
    for (msg, log_ns), (stamp_ns, xyz) in zip(refs, sent):
        assert m.stamp_nanoseconds(msg.header.stamp) == stamp_ns
        assert (msg.vector.x, msg.vector.y, msg.vector.z) == xyz
        assert msg.header.frame_id == 'base_link'
        assert log_ns >= stamp_ns  # log_time = receive time
    data = read_topics(str(tmp_path / 'bag'))
    assert np.array_equal(data.topics['/attitude_reference'].stamp_ns, [s for s, _ in sent])
    md = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    got = {t['topic_metadata']['name']: t['message_count']
           for t in md['rosbag2_bagfile_information']['topics_with_message_count']}
    assert got['/torque_command'] == 100


@pytest.mark.parametrize('topics', ['all', 'chatter,imu'])
def test_topics_outside_the_contract_are_recorded_with_their_type_from_the_graph(
        ros, tmp_path, topics):
    from rosbags.highlevel import AnyReader
    from std_msgs.msg import String

    rec = ros.add(RecorderNode(context=ros.context, parameter_overrides=[
        Parameter('output', value=str(tmp_path / 'bag')), Parameter('topics', value=topics)]))
    node, pubs = _publisher(ros)
    chatter = node.create_publisher(String, 'chatter', 10)
    assert ros.spin(10.0, until=lambda: '/chatter' in rec.received)  # discovered, typed
    for k in range(30):
        chatter.publish(String(data=f'hello {k}'))
        pubs['imu'].publish(m.euler_imu_message(node.get_clock().now().to_msg(), (0, 0, 0),
                                                (0, 0, 0)))
        ros.spin(0.01)
    ros.spin(10.0, until=lambda: rec.received.get('/chatter') == 30 and
             rec.received.get('/imu', 0) >= 25)
    counts = rec.close()
    assert counts['/chatter'] == (30, 30)
    assert counts['/imu'][0] == counts['/imu'][1] >= 25
    assert ('/torque_command' in counts) == (topics == 'all')  # every discovered topic
    with AnyReader([tmp_path / 'bag']) as reader:
        conn = next(c for c in reader.connections if c.topic == '/chatter')
        assert conn.msgtype == 'std_msgs/msg/String'
        texts = [reader.deserialize(raw, conn.msgtype).data
                 for _, _, raw in reader.messages(connections=[conn])]
    assert texts == [f'hello {k}' for k in range(30)]
    # A type without a Header has no stamp to read: its publish_time is its log time (read
    # as one, a String's length and first letters made a time; PX4's messages a negative
    # one that ended the writer thread and lost the bag).
    bag = read_topics(str(tmp_path / 'bag'))
    chatter_times = bag.topics['/chatter']
    assert np.array_equal(chatter_times.stamp_ns, chatter_times.log_ns)
    assert not np.array_equal(bag.topics['/imu'].stamp_ns, bag.topics['/imu'].log_ns)


def test_unwritable_output_is_reported_once_and_the_node_stays_up(ros, tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    rec = ros.add(RecorderNode(context=ros.context, parameter_overrides=[
        Parameter('output', value=str(blocker / 'bag'))]))
    assert rec.error.startswith('not recording: cannot create bag')
    node, pubs = _publisher(ros)
    _wait_for_subscriber(ros, pubs['ref'])
    for k in range(10):
        pubs['ref'].publish(m.vector3_stamped(node.get_clock().now().to_msg(), (0, 0, 0)))
        ros.spin(0.01)
    ros.spin(10.0, until=lambda: rec.received.get('/attitude_reference') == 10)
    assert rec.received['/attitude_reference'] == 10  # still subscribed, losses counted
    assert rec.close()['/attitude_reference'] == (10, 0)


def _recorder_process(tmp_path, ros, topics='attitude_reference', file_limit=None):
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros.domain), PYTHONPATH=ROOT)

    def limit():  # a file that cannot grow: the same write error as a full disk
        import resource
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (file_limit, file_limit))

    return subprocess.Popen(
        [*NODE_COMMAND, 'recorder', '--ros-args',
         '-p', f'output:={tmp_path / "bag"}', '-p', 'flush_period:=0.2',
         '-p', f'topics:={topics}'],
        env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        preexec_fn=limit if file_limit else None)


def _publish_for(ros, pubs, node, seconds):
    n = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pubs['ref'].publish(m.vector3_stamped(node.get_clock().now().to_msg(), (n, 0, 0)))
        n += 1
        ros.spin(0.01)
    return n


def _wait_for_subscriber(ros, pub):
    assert ros.spin(15.0, lambda: pub.get_subscription_count() > 0), 'recorder never appeared'


def test_sigkill_leaves_every_completed_chunk_readable(ros, tmp_path):
    proc = _recorder_process(tmp_path, ros)
    try:
        node, pubs = _publisher(ros)
        _wait_for_subscriber(ros, pubs['ref'])
        sent = _publish_for(ros, pubs, node, 2.0)
        ros.spin(0.5)  # > 2 flush periods after the last message
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        proc.kill()
    data = read_topics(str(tmp_path / 'bag'))
    xs = data.topics['/attitude_reference'].values[:, 0]
    # Everything up to the kill was flushed and reads back, in order, none missing in between.
    # The first samples may be lost to DDS discovery (a reliable, volatile reader matched late:
    # up to 30 on a loaded machine), which is not what this test is about.
    assert xs[-1] == sent - 1 and np.all(np.diff(xs) == 1), (xs[:3], xs[-3:], sent)
    assert xs[0] <= 50


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_close_the_file_with_its_summary(ros, tmp_path, sig):
    from mcap.reader import make_reader
    proc = _recorder_process(tmp_path, ros)
    try:
        node, pubs = _publisher(ros)
        _wait_for_subscriber(ros, pubs['ref'])
        sent = _publish_for(ros, pubs, node, 1.0)
        ros.spin(0.3)
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == 0, out
    got = re.search(r'/attitude_reference (\d+)/(\d+)', out)
    assert got and got.group(1) == got.group(2) and ' 0 lost' in out, out
    # The first samples may be lost to discovery (a reliable, volatile reader matched late: 26
    # of 87 in one run with a core kept busy); what follows the match is all there.
    assert int(got.group(1)) >= sent - 50
    with open(next(Path(tmp_path / 'bag').glob('*.mcap')), 'rb') as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics.message_count == int(got.group(1))


def test_write_error_mid_run_is_reported_once_and_the_recorder_stays_up(ros, tmp_path):
    proc = _recorder_process(tmp_path, ros, 'imu', file_limit=6_000)
    try:
        node, pubs = _publisher(ros)
        _wait_for_subscriber(ros, pubs['imu'])
        end = time.monotonic() + 2.0
        k = 0
        while time.monotonic() < end:
            noise = [random.random() for _ in range(6)]  # incompressible payload
            pubs['imu'].publish(m.euler_imu_message(node.get_clock().now().to_msg(),
                                                    noise[:3], noise[3:]))
            k += 1
            ros.spin(0.002)
        assert proc.poll() is None  # still up
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert out.count('recording stopped: cannot write') == 1, out
    assert 'File too large' in out
    assert proc.returncode == 0 and 'lost' in out and ' 0 lost' not in out
