"""
The SITL bench's figures (ros/px4_sitl.py) from what its probe records, without PX4.

The flights themselves need a PX4 SITL build (``dtdo bench px4 --px4 DIR``,
docs/px4.md); these check that the figures the bench reports are the error of
PX4's attitude against the reference, in the reference's frames and times.
"""

import math

import numpy as np
import pytest
from dtdo_attitude.core.euler import euler_nearest
from dtdo_attitude.core.px4 import attitude_setpoint, ned_frd_to_enu_flu
from dtdo_attitude.bags.ulog import GROUND_TRUTH, AttitudeSeries
from dtdo_attitude.ros.px4_sitl import SCHEDULE, _figures, _left_offboard, _truth as read_truth

T0 = 1000.0  # the probe's monotonic clock at the first heartbeat (s)


PX4_T0_US = 7_000_000  # PX4's clock at the first heartbeat (us): not the probe's


def _reference(k):
    return 0.1 * math.sin(k), -0.05 * math.cos(2 * k), 0.3 + 0.2 * math.sin(0.5 * k)


def _flight(offset, rate=100.0):
    """Odometry of a vehicle ``offset`` (rad, roll pitch yaw) off a wave reference."""
    t = np.arange(0.0, SCHEDULE['end'] + 0.5, 1.0 / rate)
    refs, odom = [], []
    for k in t:
        angles = _reference(k)
        refs.append((T0 + k, *angles))
        flown = tuple(a + o for a, o in zip(angles, offset))
        odom.append((T0 + k, attitude_setpoint(flown), (0.0, 0.0, -2.0 - 0.01 * k),
                     PX4_T0_US + int(round(k * 1e6))))
    return odom, refs


def _truth(offset, rate=100.0):
    """Return SIH's ground truth of a vehicle ``offset`` off the reference, on PX4's clock."""
    t = np.arange(-1.0, SCHEDULE['end'] + 1.0, 1.0 / rate)
    q = [attitude_setpoint(tuple(a + o for a, o in zip(_reference(k), offset))) for k in t]
    return AttitudeSeries(GROUND_TRUTH, PX4_T0_US + np.round(t * 1e6), np.array(q))


@pytest.mark.parametrize('offset', [(0.0, 0.0, 0.0), (0.01, -0.02, 0.03)])
def test_the_figures_are_the_attitude_error_against_the_reference(offset):
    odom, refs = _flight(offset)
    out = _figures(odom, refs, [T0], {'arm': 'arm: accepted'}, [0, 0])
    assert out['flown'] and out['answers'] == {'arm': 'arm: accepted'}
    # ZYX angles of the same rotation: the offsets come back per axis (to the angles' coupling
    # at these small tilts, well under 1%)
    assert out['post_fault_rms'] == pytest.approx(np.abs(offset), abs=2e-4)
    assert out['post_fault_peak'] == pytest.approx(np.abs(offset), abs=3e-4)
    assert out['odometry_hz'] == pytest.approx(100.0, rel=1e-6)
    assert out['altitude_max'] == pytest.approx(0.01 * (len(odom) - 1) / 100.0, rel=1e-6)


def test_the_truth_is_read_at_each_odometry_sample_and_the_estimate_measured_against_it():
    # the vehicle flies 0.02 / -0.01 / 0.05 rad off the reference; PX4's estimate sees it
    # 0.012 / 0.004 / -0.03 rad further off (a tilt and heading bias, as SIH's EKF has)
    true_off, bias = (0.02, -0.01, 0.05), (0.012, 0.004, -0.03)
    odom, refs = _flight(tuple(a + b for a, b in zip(true_off, bias)), rate=97.0)
    out = _figures(odom, refs, [T0], {}, [0, 0], _truth(true_off, rate=250.0))
    assert out['truth']['available'] and out['truth']['samples'] == len(odom)
    # ZYX angles of composed small rotations add per axis to well under 1% at these tilts
    assert out['truth']['post_fault_rms'] == pytest.approx(np.abs(true_off), abs=3e-4)
    assert out['post_fault_rms'] == pytest.approx(np.abs(np.add(true_off, bias)), abs=3e-4)
    err = out['estimate_error']
    assert err['post_fault_mean'] == pytest.approx(bias, abs=3e-4)
    assert err['before_fault_rms'] == pytest.approx(np.abs(bias), abs=3e-4)


def test_without_a_ground_truth_the_figures_say_why():
    odom, refs = _flight((0.0, 0.0, 0.0))
    out = _figures(odom, refs, [T0], {}, [0, 0], 'no PX4 log under rootfs/log')
    assert out['truth'] == {'available': False, 'reason': 'no PX4 log under rootfs/log'}
    assert 'estimate_error' not in out and out['post_fault_rms'] is not None
    # a log that ends before the fault (PX4 stopped logging) covers no sample after it
    short = _truth((0.0, 0.0, 0.0))
    cut = short.t_us < PX4_T0_US + 1e6 * SCHEDULE['fault']
    out = _figures(odom, refs, [T0], {}, [0, 0],
                   AttitudeSeries(GROUND_TRUTH, short.t_us[cut], short.q[cut]))
    assert not out['truth']['available'] and 'does not cover the flight after the fault' \
        in out['truth']['reason']


def test_the_flight_s_truth_comes_from_the_newest_px4_log_of_its_rootfs(tmp_path):
    from test_ulog import write_ulog

    assert read_truth(str(tmp_path)) == f'no PX4 log under {tmp_path}/log'
    truth = _truth((0.01, 0.0, 0.0))
    (tmp_path / 'log' / '2026-12-24').mkdir(parents=True)
    write_ulog(tmp_path / 'log' / '2026-12-24' / '10_00_00.ulg',
               {GROUND_TRUTH: (truth.t_us.astype(int), truth.q)})
    got = read_truth(str(tmp_path))
    assert got.t_us == pytest.approx(truth.t_us, abs=0.0)   # exact: integer microseconds
    assert got.q == pytest.approx(truth.q, abs=1e-7)        # float32 as PX4 logs it
    odom, refs = _flight((0.01, 0.0, 0.0))
    out = _figures(odom, refs, [T0], {}, [0, 0], got)
    assert out['truth']['post_fault_rms'] == pytest.approx([0.01, 0.0, 0.0], abs=2e-4)
    assert np.max(np.abs(out['estimate_error']['post_fault_rms'])) < 1e-6


def test_the_longest_odometry_gap_is_timed_and_the_gaps_after_arming_counted():
    odom, refs = _flight((0.0, 0.0, 0.0))
    # 0.4 s without odometry ending 20 s after the first heartbeat, one of 60 ms before arming
    odom = [o for o in odom if not 19.6 < o[0] - T0 < 20.0 and not 1.0 < o[0] - T0 < 1.06]
    # and one of 0.3 s after the flight's end (the probe's teardown): not the flight's
    odom = [o for o in odom if not SCHEDULE['end'] + 0.1 < o[0] - T0 < SCHEDULE['end'] + 0.4]
    gaps = _figures(odom, refs, [T0], {}, [0, 0])['odometry_gap_ms']
    assert gaps['max'] == pytest.approx(410.0, abs=1.0)  # from the sample before to the next
    assert gaps['max_at_s'] == pytest.approx(20.0, abs=0.011)
    assert gaps['over_50ms_after_arm'] == 1


def test_a_flight_without_heartbeats_or_odometry_is_not_flown():
    odom, refs = _flight((0.0, 0.0, 0.0))
    assert not _figures(odom, refs, [], {}, [0, 0])['flown']
    assert not _figures(odom[:50], refs, [T0], {}, [0, 0])['flown']


@pytest.mark.parametrize('angles', [(0.2, -0.1, 1.0), (-0.4, 0.3, -2.9), (0.0, 0.0, 3.1)])
def test_the_attitude_setpoint_round_trips_through_the_odometry_conversion(angles):
    # what the native pilot sends is what the bench reads back from PX4's odometry
    back = euler_nearest(ned_frd_to_enu_flu(attitude_setpoint(angles)), angles)
    assert back == pytest.approx(angles, abs=1e-12)


def test_px4_leaving_offboard_after_the_heartbeat_stops_is_timed_from_the_last_beat():
    beats = [T0 + 0.05 * k for k in range(100)]           # the last at T0 + 4.95
    stopped = T0 + 5.0
    modes = [(T0 + 1.0, 14, 2, False), (T0 + 4.0, 14, 2, False), (T0 + 5.5, 14, 2, False),
             (T0 + 6.1, 4, 2, True), (T0 + 7.0, 4, 2, True)]
    got = _left_offboard(modes, stopped, beats)
    assert got == {'nav_state_before': 14, 'nav_state_after': 4, 'failsafe_after': True,
                   'left_offboard_s_after_last_heartbeat': 1.15, 'armed_after': True,
                   'status_messages_after': 3}
    never = _left_offboard(modes[:3], stopped, beats)
    assert never['nav_state_after'] is None and never['left_offboard_s_after_last_heartbeat'] \
        is None and never['status_messages_after'] == 1
    # still offboard by its mode, but in failsafe: that is leaving it
    held = _left_offboard(modes[:2] + [(T0 + 6.0, 14, 2, True)], stopped, beats)
    assert held['failsafe_after'] and held['left_offboard_s_after_last_heartbeat'] == 1.05
