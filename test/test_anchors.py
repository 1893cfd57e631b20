"""The shipped-gain anchors: PX4's and the Crazyflie firmware's defaults in the batch units."""

import math

import numpy as np
import pytest

from dtdo_attitude.bench import anchors
from dtdo_attitude.bench.baselines import make
from dtdo_attitude.bench.benchmark import _scenario


def test_px4_defaults_are_the_parameters_of_the_px4_version_flown():
    # PX4-Autopilot 02e73e3b6f mc_att_control_params.c / mc_rate_control_params.c.
    p = anchors.PX4
    assert (p['MC_ROLL_P'], p['MC_PITCH_P'], p['MC_YAW_P']) == (4.0, 4.0, 2.8)
    assert (p['MC_ROLLRATE_P'], p['MC_ROLLRATE_I'], p['MC_ROLLRATE_D']) == (0.15, 0.2, 0.003)
    assert (p['MC_YAWRATE_P'], p['MC_YAWRATE_I'], p['MC_YAWRATE_D']) == (0.2, 0.1, 0.0)
    assert anchors.period('pid_px4') == pytest.approx(1 / 800, rel=1e-12)
    assert anchors.period('pid_crazyflie') == pytest.approx(1 / 500, rel=1e-12)


def test_px4_gains_become_angular_acceleration_through_the_sih_allocation():
    model = _scenario('px4_sih').model
    g = anchors.px4_defaults(model)
    # PX4 scales the roll column of its mix to norm sqrt(n/2): +-1/sqrt(2) per rotor, each of
    # SIH's rotors making 5 N at 0.2 m; the yaw column to +-1, each rotor 0.1 N m (SIH_Q_MAX).
    roll_nm, yaw_nm = 4 * 5.0 * 0.2 / math.sqrt(2.0), 4 * 0.1
    assert g['kp_rate'][0] == pytest.approx(0.15 * roll_nm / 0.025, rel=1e-9)
    assert g['ki_rate'][1] == pytest.approx(0.2 * roll_nm / 0.025, rel=1e-9)
    assert g['kd_rate'][0] == pytest.approx(0.003 * roll_nm / 0.025, rel=1e-9)
    assert g['kp_rate'][2] == pytest.approx(0.2 * yaw_nm / 0.03, rel=1e-9)
    assert g['integrator_limit'][2] == pytest.approx(0.3 * yaw_nm / 0.03, rel=1e-9)
    assert g['rate_limit'][2] == pytest.approx(math.radians(200.0), rel=1e-12)


def test_a_crazyflie_count_is_the_moment_the_legacy_mixer_makes_on_the_vehicle():
    s = _scenario('crazyflie')
    a, m = s.airframe, s.model
    unit = anchors.crazyflie_defaults(m, a)['unit']
    k = a.k_f * a.w_max ** 2 / 65535.0  # N per count and motor
    # One count of roll: m1..m4 get -1/2, -1/2, +1/2, +1/2 (power_distribution, X frame);
    # M3, M4 sit on the left, l / sqrt(2) off the x axis.
    y = a.arm_length / math.sqrt(2.0) * np.array([-1.0, -1.0, 1.0, 1.0])
    roll = float(np.sum(k * np.array([-0.5, -0.5, 0.5, 0.5]) * y))
    yaw = 4 * k * a.k_m / a.k_f   # +1, -1, +1, -1 counts against the spin directions
    assert unit[0] * m.beta[0] * m.ixx == pytest.approx(roll, rel=1e-9)
    assert unit[2] * m.beta[2] * m.izz == pytest.approx(yaw, rel=1e-9)


def test_the_crazyflie_pids_first_output_is_the_firmwares_arithmetic():
    s = _scenario('crazyflie')
    g = anchors.crazyflie_defaults(s.model, s.airframe)
    g['ref_rate_ff'] = 0.0
    ctrl = make('pid_crazyflie', s.model, g)
    ctrl.reset(1)
    dt = s.model.sample_period
    ref = np.zeros((3, 1, 3))
    ref[:, 0, 0] = math.radians(1.0)  # one degree of roll error, at rest
    u = ctrl.update(np.zeros((1, 3)), np.zeros((1, 3)), ref, np.zeros((3, 1, 3)))
    rate_sp = 6.0 * 1.0 + 3.0 * 1.0 * dt + 0.0          # kp e + ki integ + kd de/dt
    out = 250.0 * rate_sp + 500.0 * rate_sp * dt + 2.5 * rate_sp / dt
    assert u[0, 0] == pytest.approx(out * g['unit'][0], rel=1e-9)
    assert u[0, 1] == 0.0 and u[0, 2] == 0.0
