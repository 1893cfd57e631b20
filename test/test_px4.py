"""PX4's frames, clock and torque normalization (core/px4.py), against independent oracles."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from dtdo_attitude.core.exceptions import ParameterError
from dtdo_attitude.core.px4 import (SIH_QUADX_ALLOCATION, SIH_QUADX_VEHICLE, ClockMap,
                                    RotorSet, TorqueNormalizer, altitude_hold,
                                    attitude_setpoint, enu_flu_to_ned_frd, frd_flu,
                                    ned_frd_to_enu_flu, normalized_mix)

ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
FRD_FLU = np.diag([1.0, -1.0, -1.0])
_UNIT = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
    lambda v: sum(c * c for c in v) > 1e-2)

# PX4's own quad X mixer (the legacy multi_tables quad_x: roll, pitch, yaw, thrust per rotor,
# rotors 0-3 front-right, rear-left, front-left, rear-right): what its allocation normalizes to.
QUAD_X_TABLE = np.array([[-0.707107, 0.707107, 1.0, 1.0], [0.707107, -0.707107, 1.0, 1.0],
                         [0.707107, 0.707107, -1.0, 1.0], [-0.707107, -0.707107, -1.0, 1.0]])


def _sih_effectiveness(l_roll=0.2, l_pitch=0.2, t_max=5.0, q_max=0.1):
    """Return SIH's moment per actuator, from sih.cpp's quadrotor X (not from core/px4.py)."""
    return np.array([[-l_roll * t_max, l_roll * t_max, l_roll * t_max, -l_roll * t_max],
                     [l_pitch * t_max, -l_pitch * t_max, l_pitch * t_max, -l_pitch * t_max],
                     [q_max, q_max, -q_max, -q_max]])


@settings(max_examples=200, deadline=None)
@given(_UNIT)
def test_an_attitude_from_ned_frd_is_the_same_rotation_in_enu_flu(v):
    q_wxyz = np.array(v) / np.linalg.norm(v)
    r_ned_frd = Rotation.from_quat([*q_wxyz[1:], q_wxyz[0]]).as_matrix()
    expected = ENU_NED @ r_ned_frd @ FRD_FLU
    got = Rotation.from_quat(ned_frd_to_enu_flu(q_wxyz)).as_matrix()
    assert got == pytest.approx(expected, abs=1e-12)
    back = enu_flu_to_ned_frd(ned_frd_to_enu_flu(q_wxyz))
    assert abs(np.dot(back, q_wxyz)) == pytest.approx(1.0, abs=1e-12)  # same rotation, +-q


def test_a_vehicle_level_and_heading_north_yaws_90_degrees_in_enu():
    q = ned_frd_to_enu_flu((1.0, 0.0, 0.0, 0.0))
    yaw_pitch_roll = Rotation.from_quat(q).as_euler('ZYX')
    assert yaw_pitch_roll == pytest.approx([math.pi / 2, 0.0, 0.0], abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(st.tuples(*[st.floats(-10.0, 10.0)] * 3))
def test_body_vectors_map_frd_to_flu_as_the_rotation_between_them(w):
    assert frd_flu(w) == pytest.approx(tuple(FRD_FLU @ np.array(w)), abs=1e-15)
    assert frd_flu(frd_flu(w)) == pytest.approx(w, abs=0.0)


@settings(max_examples=100, deadline=None)
@given(st.tuples(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(-3.1, 3.1)))
def test_an_attitude_setpoint_is_the_references_rotation_in_px4s_frames(angles):
    roll, pitch, yaw = angles
    r_enu_flu = Rotation.from_euler('ZYX', [yaw, pitch, roll]).as_matrix()
    w, x, y, z = attitude_setpoint(angles)
    got = Rotation.from_quat([x, y, z, w]).as_matrix()
    assert got == pytest.approx(ENU_NED @ r_enu_flu @ FRD_FLU, abs=1e-12)
    assert w >= 0.0


def test_a_heading_east_in_enu_is_a_heading_east_in_ned():
    w, x, y, z = attitude_setpoint((0.0, 0.0, 0.0))  # ENU yaw 0: facing east
    assert Rotation.from_quat([x, y, z, w]).as_euler('ZYX')[0] == pytest.approx(
        math.pi / 2, abs=1e-12)  # NED yaw: 90 degrees from north


@pytest.mark.parametrize('altitude, climb, expected', [
    (2.0, 0.0, 0.5),            # at the target, still: hover
    (0.0, 0.0, 0.7),            # 2 m low: 0.1 per m
    (2.0, 1.0, 0.35),           # climbing at 1 m/s: 0.15 per m/s
    (-20.0, 0.0, 0.95),         # far below: the ceiling
    (40.0, 0.0, 0.0),           # far above: never negative
    (float('nan'), 0.0, 0.5),   # a bad sample: hover, not NaN
])
def test_the_altitude_hold_is_a_clipped_pd_that_never_passes_a_nan(altitude, climb, expected):
    got = altitude_hold(altitude, climb, target=2.0, hover=0.5, kp=0.1, kd=0.15)
    assert got == pytest.approx(expected, abs=1e-12)


def test_a_rotor_px4_thinks_twice_as_strong_makes_about_the_ten_percent_moment_fault():
    """The bench's rotor fault (CA_ROTOR0_CT 13): its moment at SIH's hover, and its coupling."""
    told = RotorSet(SIH_QUADX_ALLOCATION.px, SIH_QUADX_ALLOCATION.py, SIH_QUADX_ALLOCATION.km,
                    (13.0, 6.5, 6.5, 6.5))
    faulty, nominal = TorqueNormalizer(told, SIH_QUADX_VEHICLE), TorqueNormalizer()
    hover = (0.0, 0.0, -9.80665 / 20.0)   # SIH: 1 kg on four 5 N rotors
    # what SIH's equations make of PX4's actuators, rotor by rotor (not TorqueNormalizer's map)
    u = normalized_mix(told) @ np.array([0.0, 0.0, 0.0, *hover])
    moment = _sih_effectiveness() @ u
    assert faulty.moment((0.0, 0.0, 0.0), hover) == pytest.approx(tuple(moment), abs=1e-9)
    authority = 0.1 * np.array(nominal.full_scale)   # the airframe scenario's 10% fault
    assert np.abs(moment[:2]) == pytest.approx(authority[:2], rel=0.02)
    assert abs(moment[2]) == pytest.approx(0.028, abs=1e-3)
    assert u[0] / u[1] == pytest.approx(0.5, rel=0.01)   # rotor 1 gets half its share


def test_sih_quadx_normalizes_to_px4s_quad_x_mixer_table():
    mix = normalized_mix(SIH_QUADX_ALLOCATION)
    assert mix[:, :3] == pytest.approx(QUAD_X_TABLE[:, :3], abs=1e-6)
    assert -mix[:, 5] == pytest.approx(QUAD_X_TABLE[:, 3], abs=1e-6)  # thrust along -z
    assert np.all(mix[:, 3:5] == 0.0)  # exact: entries below 1e-3 are zeroed, as PX4 does


@settings(max_examples=100, deadline=None)
@given(st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-0.3, 0.3)),
       st.floats(0.0, 0.9))
def test_the_normalized_torque_makes_the_moment_on_sihs_rotors(moment, thrust):
    # PX4 mixes the normalized torque with its table; SIH turns the actuators into a moment.
    tau = TorqueNormalizer().normalize(moment, (0.0, 0.0, -thrust))
    u = QUAD_X_TABLE[:, :3] @ np.array(tau) + QUAD_X_TABLE[:, 3] * thrust
    assert _sih_effectiveness() @ u == pytest.approx(np.array(moment), abs=1e-6)


def test_full_scale_is_the_moment_of_the_rotors_at_their_limits():
    roll, pitch, yaw = TorqueNormalizer().full_scale
    assert roll == pytest.approx(4 * 0.707107 * 0.2 * 5.0, rel=1e-6)
    assert pitch == pytest.approx(roll, rel=1e-9) and yaw == pytest.approx(0.4, rel=1e-9)


def test_another_geometry_is_normalized_for_its_own_rotors():
    # A + frame configured as such: the same moment comes out of its own mixer.
    plus = RotorSet(px=(1.0, -1.0, 0.0, 0.0), py=(0.0, 0.0, 1.0, -1.0),
                    km=(0.05, 0.05, -0.05, -0.05), ct=(6.5,) * 4)
    vehicle = RotorSet(px=(0.25, -0.25, 0.0, 0.0), py=(0.0, 0.0, 0.25, -0.25),
                       km=(0.02, 0.02, -0.02, -0.02), ct=(8.0,) * 4)
    n = TorqueNormalizer(plus, vehicle)
    tau = n.normalize((0.3, -0.2, 0.05))
    assert n.moment(tau) == pytest.approx((0.3, -0.2, 0.05), abs=1e-12)
    assert max(abs(t) for t in tau) < 1.0


@pytest.mark.parametrize('changes, match', [
    ({'py': (1.0, -1.0, -1.0)}, r'py: expected 4 finite values, got \[1.0, -1.0, -1.0\]'),
    ({'ct': (6.5, 6.5, 0.0, 6.5)}, 'ct: expected >= 4 positive thrust coefficients'),
    ({'km': (0.05, math.nan, 0.05, 0.05)}, 'km: expected 4 finite values'),
])
def test_a_bad_rotor_set_is_refused_with_the_field_named(changes, match):
    base = dict(px=(1.0, -1.0, 1.0, -1.0), py=(1.0, -1.0, -1.0, 1.0),
                km=(0.05, 0.05, -0.05, -0.05), ct=(6.5,) * 4)
    with pytest.raises(ParameterError, match=match):
        RotorSet(**{**base, **changes})


def test_the_clock_map_follows_a_px4_clock_at_another_rate_within_the_fastest_crossing():
    rng = np.random.default_rng(1)
    c = ClockMap()
    assert c.to_local_ns(1000) is None
    rate = 0.99  # PX4 seconds per local second (SIH lockstep measured 0.99 here)
    for k in range(1000):  # 10 s of 100 Hz odometry
        local_ns = 5 * 10 ** 9 + k * 10 ** 7
        sample_us = int((local_ns - 5 * 10 ** 9) * rate / 1000) + 2_000_000
        delay_ns = int(1e6 + rng.exponential(3e6))  # >= 1 ms crossing, 3 ms mean extra
        c.observe(sample_us, local_ns + delay_ns)
    truth_ns = local_ns  # the newest sample's true local instant
    late = c.to_local_ns(sample_us) - truth_ns
    assert 0.5e6 <= late <= 2.5e6, late  # the fastest crossing (1 ms), not 10 ms/s of drift


@pytest.mark.parametrize('seconds', [1.5, 10.0])
def test_a_burst_of_slow_crossings_is_not_read_as_a_clock_rate(seconds):
    # A loaded machine delivered the last 0.7 s of odometry 5 ms slower: fitted as a rate over
    # a 1.5 s span, it mapped the newest stamps 4 ms late and growing (a fresh-clone suite).
    rng = np.random.default_rng(2)
    c = ClockMap()
    n = int(seconds * 100)
    for k in range(n):
        local_ns = 5 * 10 ** 9 + k * 10 ** 7
        slow = 5e6 if k >= n - 70 else 0.0
        c.observe(2_000_000 + k * 10_000, local_ns + int(1e6 + slow + rng.exponential(1e6)))
    late = c.to_local_ns(2_000_000 + (n - 1) * 10_000) - local_ns
    assert 0.5e6 <= late <= 2.5e6, late  # the fastest crossing, no drift


def _sih_clock(seconds, rng, rate=0.97, lag=0.35):
    """
    Yield (sample_us, arrival_ns, true_ns) of odometry from PX4 SITL's SIH as measured here.

    Recorded on this machine (/fmu/out/vehicle_odometry against its arrival): PX4's clock
    ran at 0.94-0.99 of ours, fell 0.3-0.37 s behind, then caught up in a jump; the
    samples still crossed in 1-5 ms. ``true_ns`` is when each sample was taken, on our clock.
    """
    px4_us, behind = 2_000_000.0, 0.0
    for k in range(int(seconds * 100)):
        true_ns = 5 * 10 ** 9 + k * 10 ** 7
        px4_us += 1e4 * rate
        behind += 1e-2 * (1.0 - rate)
        if behind >= lag:  # SIH catches up with the wall clock
            px4_us += behind * 1e6
            behind = 0.0
        yield int(px4_us), true_ns + int(1e6 + rng.exponential(1e6)), true_ns


def test_the_clock_map_follows_sih_s_slow_and_jumping_clock():
    # The map of the last session (rate over a minute, the jumps inside it) stamped SIH's
    # odometry 100-370 ms old: the controller zeroed its torque for stale stamps.
    rng = np.random.default_rng(4)
    c = ClockMap()
    errors = []
    for sample_us, arrival_ns, true_ns in _sih_clock(40.0, rng):
        c.observe(sample_us, arrival_ns)
        errors.append((c.to_local_ns(sample_us) - true_ns) * 1e-6)
    errors = np.array(errors[300:])  # after the first 3 s
    assert c.resets >= 2  # each catch-up starts the estimate afresh, at PX4's rate
    assert np.percentile(np.abs(errors), 99) < 10.0 and np.max(np.abs(errors)) < 30.0, (
        np.percentile(errors, [1, 50, 99]))


def test_a_px4_reboot_starts_the_clock_map_afresh():
    c = ClockMap()
    for k in range(50):
        c.observe(10_000_000 + 10_000 * k, 3 * 10 ** 9 + 10 ** 7 * k)
    c.observe(5_000, 4 * 10 ** 9)  # PX4 rebooted: its clock starts over
    assert c.resets == 1 and c.to_local_ns(5_000) == 4 * 10 ** 9
