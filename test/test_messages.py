"""Message conversions: the Imu CDR fast path against rclpy's own deserializer."""

import math

from hypothesis import given, settings, strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from sensor_msgs.msg import Imu
from std_msgs.msg import Int64MultiArray

from dtdo_attitude.ros import messages as m

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
values = st.one_of(finite, st.just(math.nan), st.just(math.inf), st.just(-math.inf))


@settings(max_examples=200, deadline=None)
@given(frame=st.text(alphabet=st.characters(codec='ascii', min_codepoint=32), max_size=40),
       sec=st.integers(-2 ** 31, 2 ** 31 - 1), nanosec=st.integers(0, 10 ** 9 - 1),
       quat=st.tuples(values, values, values, values), rates=st.tuples(values, values, values),
       cov=st.lists(finite, min_size=9, max_size=9))
def test_imu_fields_read_from_cdr_equal_the_deserialized_message(frame, sec, nanosec, quat,
                                                                 rates, cov):
    msg = Imu()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    o, w = msg.orientation, msg.angular_velocity
    o.x, o.y, o.z, o.w = quat
    w.x, w.y, w.z = rates
    msg.orientation_covariance = cov  # the fields between are skipped, not read
    msg.angular_velocity_covariance = cov
    data = serialize_message(msg)
    ref = deserialize_message(data, Imu)
    stamp, q, r = m.imu_from_cdr(data)
    assert stamp == m.stamp_nanoseconds(ref.header.stamp)
    want_q, want_r = m.imu_fields(ref)
    assert [repr(v) for v in q] == [repr(v) for v in want_q]  # bit for bit, NaN included
    assert [repr(v) for v in r] == [repr(v) for v in want_r]


def test_imu_from_cdr_declines_what_it_does_not_know():
    data = serialize_message(Imu())
    assert m.imu_from_cdr(b'\x00\x07' + data[2:]) is None    # another encapsulation
    assert m.imu_from_cdr(data[:100]) is None                  # truncated
    assert m.imu_from_cdr(data[:8]) is None


@settings(max_examples=200, deadline=None)
@given(frame=st.text(alphabet=st.characters(codec='ascii', min_codepoint=32), max_size=40),
       stamp=st.integers(0, 2 ** 31 * 10 ** 9 - 1),
       quat=st.tuples(finite, finite, finite, finite), rates=st.tuples(finite, finite, finite),
       angle_std=st.floats(0.0, 1.0), rate_std=st.floats(0.0, 1.0))
def test_the_imu_writer_gives_the_bytes_serialize_message_gives(frame, stamp, quat, rates,
                                                                angle_std, rate_std):
    template = m.imu_message(Imu().header.stamp, (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0),
                             angle_std, rate_std, frame)
    writer = m.ImuWriter(template)
    writer.write(123, (1.0, 2.0, 3.0, 4.0), (5.0, 6.0, 7.0))  # a previous sample is overwritten
    data = writer.write(stamp, quat, rates)
    when = Imu().header.stamp
    when.sec, when.nanosec = divmod(stamp, 10 ** 9)
    want = m.imu_message(when, quat, rates, angle_std, rate_std, frame)
    # Field by field (rclpy leaves the CDR padding bytes unset, so bytes may differ there).
    assert len(data) == len(serialize_message(want))
    assert deserialize_message(data, Imu) == want
    assert m.imu_from_cdr(data) == (stamp, quat, rates)


@settings(max_examples=100, deadline=None)
@given(stamp=st.integers(0, 2 ** 31 * 10 ** 9 - 1), v=st.tuples(finite, finite, finite),
       ints=st.tuples(*[st.integers(-2 ** 63, 2 ** 63 - 1)] * 6))
def test_the_tick_writers_give_the_bytes_serialize_message_gives(stamp, v, ints):
    zero = Imu().header.stamp
    when = Imu().header.stamp
    when.sec, when.nanosec = divmod(stamp, 10 ** 9)
    # Field by field (rclpy leaves the CDR padding bytes unset, so bytes may differ there).
    for writer, want, kind in [
            (m.StampedWriter(m.wrench_stamped(zero, (0.0, 0.0, 0.0)), (3, 3)),
             m.wrench_stamped(when, v), WrenchStamped),
            (m.StampedWriter(m.vector3_stamped(zero, (0.0, 0.0, 0.0)), (0, 3)),
             m.vector3_stamped(when, v), Vector3Stamped)]:
        data = writer.write(stamp, v)
        assert len(data) == len(serialize_message(want))
        assert deserialize_message(data, kind) == want
    inputs = m.Int64Writer(m.loop_inputs())
    assert deserialize_message(inputs.write(ints), Int64MultiArray) == m.loop_inputs(*ints)


@settings(max_examples=100, deadline=None)
@given(stamp=st.integers(0, 2 ** 31 * 10 ** 9 - 1), quat=st.tuples(finite, finite, finite, finite),
       frames=st.sampled_from([('world', 'base_link'), ('map', 'uav1/base_link'), ('', 'b')]))
def test_the_tf_writer_gives_the_message_tf_message_builds(stamp, quat, frames):
    from tf2_msgs.msg import TFMessage

    writer = m.TfWriter(*frames)
    writer.write(5, (1.0, 2.0, 3.0, 4.0))  # a previous transform is overwritten
    data = writer.write(stamp, quat)
    when = Imu().header.stamp
    when.sec, when.nanosec = divmod(stamp, 10 ** 9)
    want = m.tf_message(when, *frames, quat)
    assert len(data) == len(serialize_message(want))
    assert deserialize_message(data, TFMessage) == want


def test_the_benchmarks_hand_built_imu_payload_is_what_rclpy_serializes():
    from dtdo_attitude.bench.perf import imu_payload

    msg = Imu()
    msg.header.frame_id = 'base_link'
    data = imu_payload()
    assert len(data) == len(serialize_message(msg))  # (rclpy leaves its padding bytes unset)
    assert deserialize_message(data, Imu) == msg
