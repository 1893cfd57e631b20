"""
PX4's log (bags/ulog.py): SIH's ground truth read back through pyulog's parser.

The files are written here byte by byte to PX4's ULog format specification
(https://docs.px4.io/main/en/dev_log/ulog_file_format), with PX4's own message
definitions of ``vehicle_attitude`` and ``timesync_status`` as PX4 SITL logs them.
"""

import struct

import numpy as np
import pytest
from dtdo_attitude.bags.ulog import ESTIMATE, GROUND_TRUTH, newest_log, read_attitudes
from dtdo_attitude.core.exceptions import BagError
from scipy.spatial.transform import Rotation

FORMAT = ('uint64_t timestamp;uint64_t timestamp_sample;float[4] q;float[4] delta_q_reset;'
          'uint8_t quat_reset_counter;uint8_t[7] _padding0;')
SYNC_FORMAT = ('uint64_t timestamp;uint64_t remote_timestamp;int64_t observed_offset;'
               'int64_t estimated_offset;uint32_t round_trip_time;uint8_t source_protocol;'
               'uint8_t[3] _padding0;')


def _message(kind, payload):
    return struct.pack('<HB', len(payload), ord(kind)) + payload


def write_ulog(path, series, sync=None):
    """
    Write ``{topic: (t_us, q (n, 4) w x y z)}`` as a ULog file, the topics interleaved.

    ``sync`` = (t_us, estimated_offset_us) adds uXRCE-DDS's ``timesync_status``
    (with a MAVLink row between, which the reader must leave out).
    """
    out = [b'ULog\x01\x12\x35\x01' + struct.pack('<Q', 0),
           _message('B', bytes(16) + struct.pack('<3Q', 0, 0, 0)),
           _message('I', bytes([16]) + b'char[8] sys_name' + b'PX4_SITL')]
    # PX4's logger defines each topic's format under the topic's own name
    out += [_message('F', f'{topic}:{FORMAT}'.encode()) for topic in series]
    rows = []
    for msg_id, (topic, (t_us, q)) in enumerate(series.items()):
        out.append(_message('A', struct.pack('<BH', 0, msg_id) + topic.encode()))
        for t, quat in zip(t_us, q):
            # PX4's logger writes each message without its trailing padding
            payload = struct.pack('<QQ4f4fB', int(t) + 200, int(t), *quat, 0, 0, 0, 0, 0)
            rows.append((int(t), msg_id, payload))
    if sync is not None:
        msg_id = len(series)
        out.insert(3, _message('F', f'timesync_status:{SYNC_FORMAT}'.encode()))
        out.append(_message('A', struct.pack('<BH', 0, msg_id) + b'timesync_status'))
        for t, offset in zip(*sync):
            for protocol, value in ((1, 123456), (2, int(offset))):
                rows.append((int(t), msg_id, struct.pack('<QQqqIB', int(t), 0, value, value,
                                                         0, protocol)))
    for t, msg_id, payload in sorted(rows):
        out.append(_message('D', struct.pack('<H', msg_id) + payload))
    with open(path, 'wb') as fh:
        fh.write(b''.join(out))
    return path


def _wxyz(rotation):
    return rotation.as_quat()[:, [3, 0, 1, 2]]


def _truth_and_estimate(tmp_path, bias=(0.012, -0.004, 0.1)):
    t = np.arange(1_000_000, 3_000_000, 10_000)  # 100 Hz for 2 s, PX4's clock (us)
    angles = np.column_stack([0.2 * np.sin(t * 1e-6), 0.1 * np.cos(2e-6 * t), 0.3 + 0 * t])
    truth = Rotation.from_euler('xyz', angles)
    est = truth * Rotation.from_rotvec(np.tile(bias, (len(t), 1)))
    t_est = t[::2] + 4_000  # 50 Hz, in between
    path = write_ulog(tmp_path / 'flight.ulg', {
        GROUND_TRUTH: (t, _wxyz(truth)), ESTIMATE: (t_est, _wxyz(est[::2]))})
    return path, t, truth


def test_the_ground_truth_and_the_estimate_come_back_as_logged(tmp_path):
    path, t, truth = _truth_and_estimate(tmp_path)
    got = read_attitudes(path)
    assert set(got) == {GROUND_TRUTH, ESTIMATE}
    gt = got[GROUND_TRUTH]
    assert gt.t_us == pytest.approx(t.astype(float), abs=0.0)   # exact: integers as logged
    np.testing.assert_allclose(gt.q, _wxyz(truth), atol=1e-7)   # float32 as logged
    assert len(got[ESTIMATE].t_us) == len(t) // 2


def test_the_attitude_between_samples_is_the_spherical_interpolation(tmp_path):
    path, t, truth = _truth_and_estimate(tmp_path)
    gt = read_attitudes(path, (GROUND_TRUTH,))[GROUND_TRUTH]
    mid = t[:-1] + 5_000
    want = Rotation.from_quat(gt.q[:-1, [1, 2, 3, 0]])
    step = want.inv() * Rotation.from_quat(gt.q[1:, [1, 2, 3, 0]])
    half = want * Rotation.from_rotvec(0.5 * step.as_rotvec())
    got = gt.at(mid)
    # the same rotation (a quaternion's sign is free): |<q, q'>| = 1 to float32's precision
    dots = np.abs(np.sum(got * _wxyz(half), axis=1))
    assert np.all(dots > 1.0 - 1e-6)
    # outside the log there is no truth, not an extrapolation
    assert np.all(np.isnan(gt.at([t[0] - 1, t[-1] + 1])))
    # at a logged instant, the logged sample (normalized: float32 as logged, to 1e-7)
    assert gt.at([t[0]]) == pytest.approx(gt.q[:1], abs=1e-7)


def test_stamps_sent_over_dds_are_taken_back_to_px4_s_clock_with_the_offset_in_force(tmp_path):
    from dtdo_attitude.bags.ulog import read_px4_log

    path, t, _ = _truth_and_estimate(tmp_path)
    sync_t, offset = [500_000, 2_000_000], [-1_798_086_079_386_400, -1_798_086_079_391_801]
    write_ulog(path, {GROUND_TRUTH: (t, np.tile([1.0, 0, 0, 0], (len(t), 1))),
                      ESTIMATE: (t, np.tile([1.0, 0, 0, 0], (len(t), 1)))}, (sync_t, offset))
    log = read_px4_log(path)
    assert log.sync_offset_us == pytest.approx(offset, abs=0.0)  # exact: the DDS rows only
    px4 = np.array([600_000, 1_999_999, 2_000_000, 2_500_000])
    sent = px4 - np.where(px4 < 2_000_000, offset[0], offset[1])  # what uXRCE-DDS sends
    assert log.px4_clock(sent) == pytest.approx(px4, abs=0.0)     # exact: integer us
    # before the first logged offset, the first (the synchronization converged before)
    assert log.px4_clock([100_000 - offset[0]]) == pytest.approx([100_000], abs=0.0)


def test_a_log_without_the_ground_truth_is_refused_naming_what_it_has(tmp_path):
    t = np.arange(0, 1_000_000, 10_000)
    path = write_ulog(tmp_path / 'real.ulg',
                      {ESTIMATE: (t, np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 1)))})
    with pytest.raises(BagError, match=r"real\.ulg: no \['vehicle_attitude_groundtruth'\] "
                                       r"logged \(it has \['vehicle_attitude'\]"):
        read_attitudes(path)


def test_a_file_that_is_not_a_ulog_is_refused_naming_it(tmp_path):
    path = tmp_path / 'bag.mcap'
    path.write_bytes(b'\x89MCAP0\r\n' + bytes(64))
    with pytest.raises(BagError, match=r'bag\.mcap: not a readable ULog file'):
        read_attitudes(path)


def test_the_newest_log_of_a_sitl_rootfs_is_found(tmp_path):
    import os

    assert newest_log(tmp_path) is None
    old = tmp_path / 'log' / '2026-12-23' / '23_59_00.ulg'
    new = tmp_path / 'log' / '2026-12-24' / '00_00_10.ulg'
    for i, p in enumerate((old, new)):
        p.parent.mkdir(parents=True)
        p.write_bytes(b'')
        os.utime(p, (1e9 + i, 1e9 + i))
    assert newest_log(tmp_path) == str(new)
