"""Tests of :mod:`dtdo_attitude.ros.latest`: a reader the tick takes from, over real DDS."""

import time

import pytest
from builtin_interfaces.msg import Time
from rclpy.qos import ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu

from dtdo_attitude.ros import messages as m
from dtdo_attitude.ros.latest import LatestReader


def _imu(k):
    return m.euler_imu_message(Time(sec=k, nanosec=0), (0.01 * k, 0.0, 0.0), (0.0, 0.0, 0.0))


def _matched(ros, pub, reader):
    assert ros.spin(10.0, until=lambda: pub.get_subscription_count() >= 1 and
                    reader.publisher_count() >= 1)


def _take(ros, reader, timeout=5.0):
    got = []
    ros.spin(timeout, until=lambda: got.append(reader.take()) or got[-1] is not None)
    return got[-1]


def test_take_all_returns_the_newest_samples_once_and_counts_the_ones_overwritten(ros):
    from dtdo_attitude.ros.latest import WINDOW

    node = ros.node('reader')
    reader = LatestReader(node, Imu, 'imu')
    pub = ros.node('publisher').create_publisher(Imu, 'imu', m.SENSOR_QOS)
    _matched(ros, pub, reader)
    pub.publish(_imu(1))
    first = _take(ros, reader)
    assert first is not None and first.published == 1
    assert deserialize_message(first.data, Imu).header.stamp.sec == 1
    for k in range(2, 52):  # 50 more before the next take: the reader keeps the newest 32
        pub.publish(_imu(k))
    ros.spin(0.2)
    samples = reader.take_all()
    secs = [deserialize_message(s.data, Imu).header.stamp.sec for s in samples]
    assert secs == list(range(52 - WINDOW, 52))  # the newest, oldest first
    # from the publisher's sequence numbers: the first taken stands for the ones lost before it
    assert samples[0].published == 50 - WINDOW + 1 and all(s.published == 1 for s in samples[1:])
    assert abs(samples[-1].received_ns - time.time_ns()) < 5e9
    assert reader.take() is None and reader.take_all() == []  # taken once


def test_the_executor_runs_no_callback_but_the_graph_shows_the_node_subscribing(ros):
    node = ros.node('reader')
    reader = LatestReader(node, Imu, 'imu')
    assert all(s.topic_name != 'imu' for s in node.subscriptions)  # nothing to wake for
    ros.spin(10.0, until=lambda: node.get_subscriptions_info_by_topic('/imu'))
    info = node.get_subscriptions_info_by_topic('/imu')
    assert [(i.node_name, i.qos_profile.reliability) for i in info] == \
        [('reader', ReliabilityPolicy.BEST_EFFORT)]
    assert reader.topic == '/imu'


@pytest.mark.parametrize('kwargs, topic', [
    ({'namespace': 'uav1'}, '/uav1/imu'),
    ({'cli_args': ['--ros-args', '-r', 'imu:=/px4/sensor_combined']}, '/px4/sensor_combined'),
])
def test_namespace_and_remapping_apply_as_to_any_subscription(ros, kwargs, topic):
    reader = LatestReader(ros.node('reader', **kwargs), Imu, 'imu')
    assert reader.topic == topic


def test_destroy_is_idempotent(ros):
    reader = LatestReader(ros.node('reader'), Imu, 'imu')
    reader.destroy()
    reader.destroy()
