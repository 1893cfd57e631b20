"""Tests of the rosbag2-compatible MCAP writer and the bag reader (no DDS)."""

import os

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu

from dtdo_attitude.bags.mcap_io import (DELIMITER, BagWriter, QosSpec, header_stamp_ns,
                                        message_definition, read_topics, type_hash)
from dtdo_attitude.core.exceptions import BagError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_message_definition_is_rosbag2_ros2msg():
    from ament_index_python.packages import get_package_share_directory

    text = message_definition('sensor_msgs/msg/Imu')
    # Wherever the overlay put sensor_msgs (the first AMENT_PREFIX_PATH entry is the
    # workspace under colcon test, not the venv).
    with open(os.path.join(get_package_share_directory('sensor_msgs'), 'msg', 'Imu.msg'),
              encoding='utf-8') as fh:
        top = fh.read().rstrip('\n')
    assert text.startswith(top + '\n' + DELIMITER + '\n')
    blocks = text.split(DELIMITER + '\n')[1:]
    names = [b.splitlines()[0] for b in blocks]
    assert names == ['MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time',
                     'MSG: geometry_msgs/Quaternion', 'MSG: geometry_msgs/Vector3']
    assert len(DELIMITER) == 80


def test_type_hash_is_rihs01():
    assert type_hash('geometry_msgs/msg/Vector3Stamped').startswith('RIHS01_')
    with pytest.raises(BagError, match='expected pkg/msg/Type'):
        type_hash('Vector3Stamped')


def _vec(sec, nsec, xyz, frame='base_link'):
    msg = Vector3Stamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
    msg.header.frame_id = frame
    msg.vector.x, msg.vector.y, msg.vector.z = xyz
    return msg


def _write_sample(directory, n=200, close=True):
    w = BagWriter(str(directory), chunk_size=4096, custom_data={'scenario': 'unit'})
    w.add_topic('/vec', 'geometry_msgs/msg/Vector3Stamped')
    w.add_topic('/imu', 'sensor_msgs/msg/Imu', QosSpec('keep_last', 5, 'best_effort'))
    w.add_topic('/tq', 'geometry_msgs/msg/WrenchStamped')
    sent = []
    for k in range(n):
        v = _vec(1_797_000_000 + k, 123 + k, (0.1 * k, -2.0, 1e-9 * k), 'f' * (k % 7))
        w.write('/vec', serialize_message(v), 10_000 + k)
        imu = Imu()
        imu.header.stamp.sec = k
        imu.orientation.w = 1.0
        imu.angular_velocity.y = 0.5 * k
        w.write('/imu', serialize_message(imu), 10_000 + k)
        tq = WrenchStamped()
        tq.header.stamp.nanosec = k
        tq.wrench.torque.x, tq.wrench.torque.z = float(k), -float(k)
        w.write('/tq', serialize_message(tq), 10_000 + k)
        sent.append(v)
    if close:
        w.close()
    return w, sent


def test_writer_makes_a_rosbag2_jazzy_bag(tmp_path):
    from mcap.reader import make_reader
    bag = tmp_path / 'run'
    w, _ = _write_sample(bag)
    assert sorted(os.listdir(bag)) == ['metadata.yaml', 'run_0.mcap']
    with open(bag / 'run_0.mcap', 'rb') as fh:
        reader = make_reader(fh)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert set(schemas) == {'geometry_msgs/msg/Vector3Stamped', 'sensor_msgs/msg/Imu',
                                'geometry_msgs/msg/WrenchStamped'}
        assert all(s.encoding == 'ros2msg' for s in schemas.values())
        ch = {c.topic: c for c in summary.channels.values()}
        assert ch['/imu'].message_encoding == 'cdr'
        qos = yaml.safe_load(ch['/imu'].metadata['offered_qos_profiles'])
        assert qos[0]['reliability'] == 'best_effort' and qos[0]['depth'] == 5
        assert ch['/imu'].metadata['topic_type_hash'] == type_hash('sensor_msgs/msg/Imu')
        assert summary.statistics.chunk_count > 3
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        info = yaml.safe_load(meta['rosbag2']['serialized_metadata'])
        assert info['storage_identifier'] == 'mcap' and info['message_count'] == 600
    md = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert md['version'] == 9 and md['relative_file_paths'] == ['run_0.mcap']
    assert {t['topic_metadata']['name']: t['message_count']
            for t in md['topics_with_message_count']} == {'/vec': 200, '/imu': 200, '/tq': 200}
    assert md['custom_data'] == {'scenario': 'unit'}
    assert w.counts() == {t: (200, 200) for t in ('/vec', '/imu', '/tq')}


@pytest.mark.parametrize('target', ['dir', 'file'])
def test_rosbags_and_mcap_ros2_decode_fields_equal_to_what_was_written(tmp_path, target):
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    from pathlib import Path

    bag = tmp_path / 'run'
    _, sent = _write_sample(bag)
    path = bag if target == 'dir' else bag / 'run_0.mcap'
    with AnyReader([Path(path)]) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert conns['/vec'].msgtype == 'geometry_msgs/msg/Vector3Stamped'
        if target == 'dir':  # metadata.yaml carries the counts; a bare .mcap has no summary
            assert conns['/imu'].msgcount == 200
        got = [reader.deserialize(raw, c.msgtype) for c, _, raw in
               reader.messages(connections=[conns['/vec']])]
    for a, b in zip(got, sent):
        assert (a.header.stamp.sec, a.header.stamp.nanosec) == (b.header.stamp.sec,
                                                                b.header.stamp.nanosec)
        assert a.header.frame_id == b.header.frame_id
        assert (a.vector.x, a.vector.y, a.vector.z) == (b.vector.x, b.vector.y, b.vector.z)
    decoded = [m.ros_msg for m in read_ros2_messages(str(bag / 'run_0.mcap'), topics=['/imu'])]
    assert [m.angular_velocity.y for m in decoded] == [0.5 * k for k in range(200)]


def test_fast_reader_matches_the_generic_decoder(tmp_path):
    bag = tmp_path / 'run'
    _, sent = _write_sample(bag)
    data = read_topics(str(bag))
    assert data.custom_data == {'scenario': 'unit'}
    vec = data.topics['/vec']
    assert np.array_equal(vec.values, [[m.vector.x, m.vector.y, m.vector.z] for m in sent])
    assert vec.stamp_ns[3] == (1_797_000_003) * 10 ** 9 + 126
    assert vec.log_ns[0] == 10_000
    tq = data.topics['/tq']
    assert np.array_equal(tq.values[:, 0], np.arange(200)) and np.array_equal(
        tq.values[:, 2], -np.arange(200))
    assert data.topics['/imu'].raw[7].angular_velocity.y == 3.5


def test_header_stamp_is_read_from_cdr():
    assert header_stamp_ns(serialize_message(_vec(12, 34, (0, 0, 0)))) == 12 * 10 ** 9 + 34
    assert header_stamp_ns(b'\x00') is None


def test_truncated_bag_keeps_every_complete_chunk(tmp_path):
    bag = tmp_path / 'run'
    w, _ = _write_sample(bag, close=False)
    w.flush()  # what the recorder does every flush_period
    w._fh.close()  # the process dies: no summary, no footer
    path = bag / 'run_0.mcap'
    size = path.stat().st_size
    with open(path, 'r+b') as fh:
        fh.truncate(size - 2000)  # and the last chunks are cut short
    data = read_topics(str(path))
    n = len(data.topics['/vec'].values)
    assert 100 < n < 200
    assert np.array_equal(data.topics['/vec'].values[:, 0], 0.1 * np.arange(n))


@pytest.mark.parametrize('content,match', [
    (b'not a bag at all', 'not an MCAP file'),
    (b'\x89MCAP0\r\n' + b'\x01' * 3, 'not a readable MCAP bag'),
])
def test_bad_files_give_one_clear_error(tmp_path, content, match):
    p = tmp_path / 'x.mcap'
    p.write_bytes(content)
    with pytest.raises(BagError, match=match):
        read_topics(str(p))


def test_missing_path_and_empty_dir(tmp_path):
    with pytest.raises(BagError, match='no such bag'):
        read_topics(str(tmp_path / 'nope'))
    with pytest.raises(BagError, match='no .mcap file'):
        read_topics(str(tmp_path))


def test_writer_refuses_a_non_empty_directory(tmp_path):
    (tmp_path / 'x').write_text('keep me')
    with pytest.raises(BagError, match='exists and is not empty'):
        BagWriter(str(tmp_path))
    assert (tmp_path / 'x').read_text() == 'keep me'


@pytest.mark.parametrize('timestamp', [0, 1 << 31, (1 << 64) - 1])
def test_a_message_without_a_header_is_written_at_its_log_time(tmp_path, timestamp):
    # PX4's VehicleOdometry starts with a uint64 of microseconds, not a Header: read as one,
    # its bits made a stamp before 1970 that the MCAP writer refused, ending the recorder's
    # writer thread. Its publish_time is its log time; the message is written whole.
    from px4_msgs.msg import VehicleOdometry

    w = BagWriter(str(tmp_path / 'px4'))
    w.add_topic('/fmu/out/vehicle_odometry', 'px4_msgs/msg/VehicleOdometry')
    w.write('/fmu/out/vehicle_odometry',
            serialize_message(VehicleOdometry(timestamp=timestamp, timestamp_sample=timestamp)),
            1_700_000_000_000_000_000)
    w.close()
    data = read_topics(str(tmp_path / 'px4')).topics['/fmu/out/vehicle_odometry']
    assert data.stamp_ns.tolist() == data.log_ns.tolist() == [1_700_000_000_000_000_000]
    assert data.raw[0].timestamp_sample == timestamp
