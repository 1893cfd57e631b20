"""Identification from one flight: inertia, motor time constant and delay, with intervals."""

import numpy as np
import pytest
from scipy import signal

from dtdo_attitude.analysis.sysid import LinearActuator, identify
from dtdo_attitude.bench.identify import MODEL_OFF, TRANSPORT, TRUTH, flight as _flight
from dtdo_attitude.core.exceptions import IdentificationError

TRUTH_J = np.array([TRUTH['ixx'], TRUTH['iyy'], TRUTH['izz']])


def _check(res, tau, delay, inside=True):
    assert all(res.identified)
    err = np.abs(res.inertia / TRUTH_J - 1.0)
    assert np.all(err < 0.05), res.inertia
    assert abs(res.motor_time_constant / tau - 1.0) < 0.10
    assert abs(res.input_delay - delay) < 0.002
    if inside:
        lo, hi = res.inertia_ci.T
        assert np.all((lo <= TRUTH_J) & (TRUTH_J <= hi)), res.inertia_ci
        assert res.motor_time_constant_ci[0] <= tau <= res.motor_time_constant_ci[1]
        assert res.input_delay_ci[0] <= delay <= res.input_delay_ci[1]


@pytest.mark.slow
@pytest.mark.parametrize('rate', [100.0, 1000.0])
def test_thirty_seconds_of_excitation_identify_the_vehicle_within_its_intervals(rate):
    flight, rotors = _flight(rate)
    assert np.max(np.abs(flight.error[flight.t > 1.0])) < 0.05  # flying while excited
    res = identify(flight.imu_t, flight.imu_w, flight.t, flight.torque,
                   (flight.t, flight.excitation), actuator=rotors)
    _check(res, 0.04, TRANSPORT)
    # The rotor model fits to the gyro's noise (1 mrad/s): nothing left unexplained.
    assert np.all(res.residual_rms < 1.3e-3)


@pytest.mark.slow
def test_a_controller_whose_model_is_far_off_still_yields_the_truth():
    # 40% under in inertia, the motors thought twice as slow: it still flies, and the
    # flight identifies the vehicle, not the controller's model.
    flight, rotors = _flight(250.0, model=MODEL_OFF)
    assert not flight.diverged
    res = identify(flight.imu_t, flight.imu_w, flight.t, flight.torque,
                   (flight.t, flight.excitation), actuator=rotors)
    _check(res, 0.04, TRANSPORT)


@pytest.mark.slow
def test_a_lag_of_the_torque_alone_is_biased_where_the_rotors_swing_far():
    # 1 mrad of attitude noise makes the yaw command chatter into its limit: the rotors
    # then leave the small-signal regime, and a lag of the torque alone misses it.
    flight, rotors = _flight(100.0)
    args = (flight.imu_t, flight.imu_w, flight.t, flight.torque, (flight.t, flight.excitation))
    linear = identify(*args, actuator=LinearActuator())
    rotor = identify(*args, actuator=rotors)
    assert np.max(np.abs(rotor.inertia / TRUTH_J - 1.0)) < 0.01
    assert np.max(linear.residual_rms) > 5.0 * np.max(rotor.residual_rms)


def test_an_axis_never_excited_is_named_and_not_guessed():
    flight, rotors = _flight(250.0, duration=9.9, noise=0.0)  # roll only (2 + 8 s)
    res = identify(flight.imu_t, flight.imu_w, flight.t, flight.torque,
                   (flight.t, flight.excitation), actuator=rotors)
    assert res.identified == (True, False, False)
    assert res.notes[1] == res.notes[2] == 'not excited in this flight'
    assert np.isnan(res.inertia[1]) and res.as_json()['iyy'] is None
    # Noise-free, the interval is 1.2e-5 wide relative; the rate damping fitted (this body
    # has none, the fit found 9e-7 N m s/rad) moved its edge 1.7e-6 under the truth.
    lo, hi = res.as_json()['ixx_ci']
    assert lo * (1 - 1e-5) <= 0.00584 <= hi * (1 + 1e-5), (lo, hi)


def test_a_flight_without_excitation_or_samples_is_refused_with_the_reason():
    t = np.arange(100) * 0.01
    with pytest.raises(IdentificationError, match=r'at least 200 imu samples .* got 100'):
        identify(t, np.zeros((100, 3)), t, np.zeros((100, 3)))
    t = np.arange(3000) * 0.001
    quiet = (t, np.zeros((3000, 3)))  # a sysid topic that never moved
    with pytest.raises(IdentificationError, match=r'no axis has an excitation window'):
        identify(t, np.zeros((3000, 3)), t, np.zeros((3000, 3)), quiet)


def test_rates_that_do_not_answer_the_torque_are_not_identified():
    rng = np.random.default_rng(3)
    t = np.arange(20000) * 1e-3
    u = rng.choice([-1e-3, 1e-3], size=(20000, 3))
    with pytest.raises(IdentificationError, match=r'no axis identified: roll: '):
        identify(t, rng.normal(0.0, 1e-3, (20000, 3)), t, u, (t, u))


def _damped_axes(c, seed, tau=0.04, amp=0.05, window=4.0, dt=2.5e-4):
    r"""
    Return identify's arguments for a damped axis.

    :math:`J \dot\omega = x - c\,\omega`, the torque x lagging 100 Hz commands by
    ``tau``: 40 ms PRBS bits, one axis per ``window``, a 250 Hz gyro with 1 mrad/s of
    noise (``seed``'s). Exact to first order in ``dt``.
    """
    rng = np.random.default_rng(seed)
    bits = rng.choice([-1.0, 1.0], size=int(3 * window / 0.04))
    cmd_t = np.arange(int(3 * window / 0.01) + 100) * 0.01
    u, on = np.zeros((len(cmd_t), 3)), cmd_t < 3 * window
    k = np.minimum((cmd_t // 0.04).astype(int), len(bits) - 1)
    u[np.where(on)[0], (cmd_t[on] // window).astype(int)] = amp * bits[k[on]]
    t = np.arange(0.0, cmd_t[-1], dt)
    a = np.exp(-dt / tau)
    x = signal.lfilter([0.0, 1.0 - a], [1.0, -a], u[np.searchsorted(cmd_t, t, 'right') - 1],
                       axis=0)
    w = np.column_stack([signal.lfilter([0.0, dt / TRUTH_J[j]],
                                        [1.0, -np.exp(-c[j] / TRUTH_J[j] * dt)], x[:, j])
                         for j in range(3)])[::16]
    return t[::16], w + rng.normal(0.0, 1e-3, w.shape), cmd_t, u, (cmd_t, u)


@pytest.mark.slow
def test_a_rate_damping_is_fitted_where_the_body_has_one():
    # c/J 0.5 /s on every axis (RotorPy's crazyflie: 0.3-0.5). Without the damping the
    # inertia comes out 1.1-3.2% high on average over the axes (seeds 0-2); with it
    # 0.7-1.3% off. The damping itself is weakly determined (nearly collinear with the
    # motor lag over 30 ms segments): positive, not precise (yaw 0.13-0.6 of the truth).
    errors = []
    for seed in range(3):
        args = _damped_axes(0.5 * TRUTH_J, seed)
        plain, damped = identify(*args), identify(*args, damping=True)
        assert np.all(damped.damping > 0.0) and damped.extra['damping_at_zero'] == [], damped
        errors.append([np.mean(np.abs(r.inertia / TRUTH_J - 1.0)) for r in (plain, damped)])
    plain_err, damped_err = np.array(errors).T
    assert np.all(damped_err < 0.015) and np.mean(damped_err) < 0.5 * np.mean(plain_err), errors


def test_a_damping_the_fit_would_make_negative_is_held_at_zero_the_fit_without_it():
    # A rate that grows on its own (c < 0: no drag does that) has each axis' free damping
    # negative: held at the bound c = 0, each axis is then the fit without the damping.
    args = _damped_axes(-0.5 * TRUTH_J, seed=0)
    plain, damped = identify(*args), identify(*args, damping=True)
    assert damped.extra['damping_at_zero'] == ['roll', 'pitch', 'yaw']
    assert np.all(damped.damping == 0.0)  # exact: the bound itself, no arithmetic
    np.testing.assert_allclose(damped.inertia, plain.inertia, rtol=1e-9)
    np.testing.assert_allclose(damped.inertia_ci, plain.inertia_ci, rtol=1e-9)
    assert damped.motor_time_constant == pytest.approx(plain.motor_time_constant, rel=1e-9)
