"""
The SITL bench's figures (ros/px4_sitl.py) from what its probe records, without PX4.

The flights themselves need a PX4 SITL build (``dtdo bench px4 --px4 DIR``,
docs/px4.md); these check that the figures the bench reports are the error of
PX4's attitude against the reference, in the reference's frames and times.
"""

import math
from dataclasses import replace

import numpy as np
import pytest
from dtdo_attitude.bags.ulog import ESTIMATE, GROUND_TRUTH, AttitudeSeries, Px4Log
from dtdo_attitude.core.euler import euler_nearest
from dtdo_attitude.core.px4 import attitude_setpoint, ned_frd_to_enu_flu
from dtdo_attitude.core.exceptions import ParameterError
from dtdo_attitude.ros.px4_sitl import (LOOP_S, NOISE_SCALES, SCHEDULE, _figures,
                                        _left_offboard, _truth as read_truth,
                                        sih_noise_scale)

T0 = 1000.0  # the probe's monotonic clock at the first heartbeat (s)


PX4_T0_US = 7_000_000  # PX4's clock at the first heartbeat (us): not the probe's
# uXRCE-DDS stamps on the agent's clock: PX4's minus timesync_status.estimated_offset,
# which moves by 3 ms at PX4's 12 s (as it drifts on SITL)
SYNC_T_US, SYNC_OFFSET_US = np.array([0.0, 12e6]), np.array([-1.798e15, -1.798e15 - 3000.0])


def _wire(t_px4_us):
    """Return the stamp uXRCE-DDS sends of PX4's instant ``t_px4_us``."""
    i = np.searchsorted(SYNC_T_US, t_px4_us, side='right') - 1
    return int(t_px4_us - SYNC_OFFSET_US[i])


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
                     _wire(PX4_T0_US + round(k * 1e6))))
    return odom, refs


def _series(topic, offset, rate):
    t = np.arange(-1.0, SCHEDULE['end'] + 1.0, 1.0 / rate)
    q = [attitude_setpoint(tuple(a + o for a, o in zip(_reference(k), offset))) for k in t]
    return AttitudeSeries(topic, PX4_T0_US + np.round(t * 1e6), np.array(q))


def _log(true_offset, flown_offset=None, rate=100.0, sync=(SYNC_T_US, SYNC_OFFSET_US)):
    """
    Return the PX4 log of a vehicle ``true_offset`` off the reference (SIH's truth).

    Its estimate (what the odometry carries) ``flown_offset`` off, on PX4's clock.
    """
    flown = true_offset if flown_offset is None else flown_offset
    return Px4Log('flight.ulg', _series(GROUND_TRUTH, true_offset, rate),
                  _series(ESTIMATE, flown, 250.0), *sync)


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
    flown = tuple(a + b for a, b in zip(true_off, bias))
    odom, refs = _flight(flown, rate=97.0)
    out = _figures(odom, refs, [T0], {}, [0, 0], _log(true_off, flown, rate=250.0))
    assert out['truth']['available'] and out['truth']['samples'] == len(odom)
    # the odometry's stamps came back to PX4's clock: the logged estimate there is the
    # odometry's (to the interpolation between 250 Hz samples of the wave)
    assert out['truth']['clock_check_rad'] < 2e-5
    # ZYX angles of composed small rotations add per axis to well under 1% at these tilts
    assert out['truth']['post_fault_rms'] == pytest.approx(np.abs(true_off), abs=3e-4)
    assert out['post_fault_rms'] == pytest.approx(np.abs(flown), abs=3e-4)
    err = out['estimate_error']
    assert err['post_fault_mean'] == pytest.approx(bias, abs=3e-4)
    assert err['before_fault_rms'] == pytest.approx(np.abs(bias), abs=3e-4)
    assert err['post_fault_change_rms'] == pytest.approx([0.0] * 3, abs=2e-5)  # a bias stays


def test_what_the_estimate_s_error_does_within_the_loop_s_40_ms_is_measured_from_the_log():
    # PX4's estimate wobbles 2 mrad at 5 Hz in roll about the truth: over 40 ms its error
    # changes by 2 A sin(pi f D) cos(...), RMS sqrt(2) A sin(pi f D) = 1.66e-3 rad
    amp, f = 2e-3, 5.0
    odom, refs = _flight((0.0, 0.0, 0.0), rate=97.0)
    t = np.arange(-1.0, SCHEDULE['end'] + 1.0, 1.0 / 250.0)
    wobble = [attitude_setpoint(tuple(a + o for a, o in zip(
        _reference(k), (amp * math.sin(2 * math.pi * f * k), 0.0, 0.0)))) for k in t]
    log = Px4Log('flight.ulg', _series(GROUND_TRUTH, (0.0,) * 3, 250.0),
                 AttitudeSeries(ESTIMATE, PX4_T0_US + np.round(t * 1e6), np.array(wobble)),
                 SYNC_T_US, SYNC_OFFSET_US)
    change = _figures(odom, refs, [T0], {}, [0, 0], log)['estimate_error'][
        'post_fault_change_rms']
    expected = math.sqrt(2.0) * amp * math.sin(math.pi * f * LOOP_S)
    assert LOOP_S == 0.04 and change[0] == pytest.approx(expected, rel=0.02)
    assert change[1:] == pytest.approx([0.0, 0.0], abs=1e-4)  # ZYX coupling at these tilts


def test_stamps_read_on_the_wrong_clock_show_in_the_clock_check():
    odom, refs = _flight((0.0, 0.0, 0.0))
    # the synchronization's offset ignored: every instant 1.8e15 us off, none in the log
    none = _figures(odom, refs, [T0], {}, [0, 0], _log((0.0,) * 3, sync=(np.empty(0),) * 2))
    assert not none['truth']['available']
    # its 3 ms step missed: after PX4's 12 s the truth is read 3 ms late, and it shows
    late = _log((0.0,) * 3, sync=(SYNC_T_US[:1], SYNC_OFFSET_US[:1]))
    out = _figures(odom, refs, [T0], {}, [0, 0], late)
    assert out['truth']['clock_check_rad'] > 2e-4   # the wave turns ~0.1 rad/s: 0.3 mrad


def test_without_a_ground_truth_the_figures_say_why():
    odom, refs = _flight((0.0, 0.0, 0.0))
    out = _figures(odom, refs, [T0], {}, [0, 0], 'no PX4 log under rootfs/log')
    assert out['truth'] == {'available': False, 'reason': 'no PX4 log under rootfs/log'}
    assert 'estimate_error' not in out and out['post_fault_rms'] is not None
    # a log that ends before the fault (PX4 stopped logging) covers no sample after it
    log = _log((0.0, 0.0, 0.0))
    cut = log.truth.t_us < PX4_T0_US + 1e6 * SCHEDULE['fault']
    short = replace(log, truth=AttitudeSeries(GROUND_TRUTH, log.truth.t_us[cut],
                                              log.truth.q[cut]))
    out = _figures(odom, refs, [T0], {}, [0, 0], short)
    assert not out['truth']['available'] and 'does not cover the flight after the fault' \
        in out['truth']['reason']


def test_the_flight_s_truth_comes_from_the_newest_px4_log_of_its_rootfs(tmp_path):
    from test_ulog import write_ulog

    assert read_truth(str(tmp_path)) == f'no PX4 log under {tmp_path}/log'
    log = _log((0.01, 0.0, 0.0))
    (tmp_path / 'log' / '2026-12-24').mkdir(parents=True)
    write_ulog(tmp_path / 'log' / '2026-12-24' / '10_00_00.ulg',
               {GROUND_TRUTH: (log.truth.t_us.astype(int), log.truth.q),
                ESTIMATE: (log.estimate.t_us.astype(int), log.estimate.q)},
               sync=(SYNC_T_US, SYNC_OFFSET_US))
    got = read_truth(str(tmp_path))
    assert got.truth.t_us == pytest.approx(log.truth.t_us, abs=0.0)  # exact: integer us
    assert got.truth.q == pytest.approx(log.truth.q, abs=1e-7)       # float32 as logged
    assert got.sync_offset_us == pytest.approx(SYNC_OFFSET_US, abs=0.0)  # exact: int64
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


def test_px4_logs_its_default_topics_and_the_torque_and_motors_at_full_rate():
    # SDLOG_PROFILE is a bit mask (PX4 src/modules/logger/logged_topics.h): the SITL default
    # 131 (default, estimator replay, vision and avoidance) must stay, since the truth is
    # read from those topics, and bit 3 (system identification) adds the 250 Hz torque
    # setpoints and motor commands the plant's response is fitted from.
    from dtdo_attitude.ros.px4_sitl import PX4_PARAMS

    profile = int(PX4_PARAMS['SDLOG_PROFILE'])
    assert profile & 131 == 131
    assert profile & (1 << 3)


# SIH's gyro noise when armed (simulator_sih/sih.cpp): 0.14 / 0.07 / 0.03 rad/s a 4 ms step;
# through PX4's 40 Hz filter its 100 Hz odometry carries about 0.10 / 0.045 / 0.024 rad/s
SIH_ODOMETRY_RATE_NOISE = 0.10
SIH_AXES = (1.0, 0.45, 0.24)


def _sih_offline(rate_noise):
    """Fly the bench's scenario offline as SITL does: the three files, SIH's noise and clock."""
    import os

    import yaml
    from dtdo_attitude.bench.liveloop import fly
    from dtdo_attitude.live.control_loop import LoopOptions
    from dtdo_attitude.params.nodes import PX4_SIH_FILES
    from dtdo_attitude.params.scenario import flatten, load
    from dtdo_attitude.sim.noise import SensorNoise
    from dtdo_attitude.sim.sensor import TimingSpec

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    values = {}
    for f in PX4_SIH_FILES[1:]:  # offboard.yaml, then sih.yaml, over the airframe's file
        with open(os.path.join(root, f), encoding='utf-8') as fh:
            values.update(flatten(yaml.safe_load(fh)['/**']['ros__parameters']))
    options = LoopOptions(state_timeout=values.pop('state_timeout'))
    values.pop('joint_limit')
    scenario = load('airframe', values, 'px4_sih')
    # SIH steps its 50 ms lag only in the 64% of its steps with a new setpoint (docs/px4.md)
    scenario = replace(scenario, airframe=replace(scenario.airframe, motor_time_constant=0.078))
    noise = SensorNoise(2e-4 if rate_noise else 0.0, rate_noise, seed=0, run_ids=[0],
                        rate_axes=SIH_AXES)
    odometry = TimingSpec(rate=100.0, latency=0.004, jitter=0.009, drop=0.007)
    result = fly(scenario, odometry, options, seed=0, transport=0.03, noise=noise)
    return result.rms_after(scenario.fault_time + 1.0)


@pytest.mark.slow
def test_offline_sih_s_gyro_noise_makes_the_roll_error_sitl_measures_and_twice_pitch_s():
    """docs/px4.md: the noise, not the loop, is what keeps SITL's roll from 2e-3."""
    noisy, clean = _sih_offline(SIH_ODOMETRY_RATE_NOISE), _sih_offline(0.0)
    assert 5e-3 <= noisy[0] <= 1.5e-2      # SITL, on the odometry: 0.0067-0.0091 rad
    assert noisy[0] >= 1.3 * noisy[1]      # SITL: 1.4-1.9x pitch's
    assert clean[0] <= 3e-3 and noisy[0] >= 3.0 * clean[0]


@pytest.mark.parametrize('environ, expected', [
    ({}, {}),
    ({'SIH_GYRO_NOISE_SCALE': '0'}, {'gyro': 0.0, 'accel': 1.0}),
    ({'SIH_GYRO_NOISE_SCALE': '0.5', 'SIH_ACCEL_NOISE_SCALE': '0'}, {'gyro': 0.5, 'accel': 0.0}),
])
def test_the_noise_scales_of_a_patched_sih_are_read_from_its_variables(environ, expected):
    assert sih_noise_scale(environ) == expected


def test_a_noise_scale_that_is_not_a_number_is_refused_naming_it():
    with pytest.raises(ParameterError, match=r"SIH_GYRO_NOISE_SCALE: expected a number, got 'x'"):
        sih_noise_scale({'SIH_GYRO_NOISE_SCALE': 'x'})


def test_the_sih_patch_scales_the_noise_sih_draws_by_the_variables_the_bench_reads():
    import os

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, 'tools', 'px4', 'sih_noise_scale.patch'), encoding='utf-8') as fh:
        patch = fh.read()
    removed = [ln for ln in patch.splitlines() if ln.startswith('-\t')]
    assert any('noiseGauss3f(0.14f, 0.07f, 0.03f)' in ln for ln in removed)  # sih.cpp, armed
    for name in NOISE_SCALES.values():
        assert f'getenv("{name}")' in patch
