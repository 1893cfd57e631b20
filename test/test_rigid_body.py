"""Tests of the rigid-body quadrotor: RotorPy as the peer oracle, mixer limits, rotor faults."""

import math

import numpy as np
import pytest

from hypothesis import given, settings, strategies as st

from dtdo_attitude.core.euler import (body_to_euler_rates, euler_nearest, euler_rates_to_body,
                                      quaternion_from_euler)
from dtdo_attitude.core.exceptions import ParameterError
from dtdo_attitude.core.model import QuadModel
from dtdo_attitude.core.airframe import GRAVITY, Airframe
from dtdo_attitude.sim.rigid_body import RigidBodyPlant, RotorFault, euler_nearest_array

# RotorPy's hummingbird_params (mass, inertia, arm, k_eta, k_m, tau_m, speed limits).
HUMMINGBIRD = dict(mass=0.5, inertia=(3.65e-3, 3.68e-3, 7.03e-3, 0.0, 0.0, 0.0),
                   arm_length=0.17, geometry='x', k_f=5.57e-6, k_m=1.36e-7, w_min=0.0,
                   w_max=1500.0, motor_time_constant=0.005)


def _plant(**changes):
    af = Airframe(**{**HUMMINGBIRD, **changes})
    model = QuadModel(arm_length=af.arm_length, ixx=af.inertia[0], iyy=af.inertia[1],
                      izz=af.inertia[2])
    return RigidBodyPlant(model, af, max_step=2.5e-4), af


@pytest.mark.slow
def test_attitude_and_body_rates_agree_with_rotorpy_to_1e6_over_2s():
    import rotorpy.vehicles.multirotor as rotorpy  # pinned in requirements.txt: never skipped
    from rotorpy.vehicles.hummingbird_params import quad_params

    params = dict(quad_params)
    params['Ixy'] = 2e-5  # a full inertia matrix: the gyroscopic term couples the axes
    plant, af = _plant(inertia=(3.65e-3, 3.68e-3, 7.03e-3, 2e-5, 0.0, 0.0))
    hover = af.hover_speed
    state = {'x': np.zeros(3), 'v': np.zeros(3), 'q': np.array([0.0, 0.0, 0.0, 1.0]),
             'w': np.zeros(3), 'wind': np.zeros(3), 'rotor_speeds': np.full(4, hover)}
    peer = rotorpy.Multirotor(params, initial_state=state, control_abstraction='cmd_ctbm',
                              aero=False, integrator_kwargs={'method': 'DOP853', 'rtol': 1e-12,
                                                             'atol': 1e-12})
    t0 = plant.model.sample_period
    worst_q = worst_w = 0.0
    for k in range(200):
        t = k * t0
        u = (2e-3 * math.sin(2.0 * t) / af.arm_length, -1.5e-3 * math.cos(3.0 * t) / af.arm_length,
             4e-4 * math.sin(1.3 * t))
        moment = np.array(plant.model.torque(u))
        thrust = af.mass * GRAVITY / max(math.cos(plant.attitude[0, 0])
                                         * math.cos(plant.attitude[0, 1]), 0.3)
        plant.advance(u)
        state = peer.step(state, {'cmd_thrust': thrust, 'cmd_moment': moment}, t0)
        q = state['q'] * np.sign(state['q'][3] * plant.quaternion[0, 3])
        worst_q = max(worst_q, np.max(np.abs(q - plant.quaternion[0])))
        worst_w = max(worst_w, np.max(np.abs(state['w'] - plant.body_rates[0])))
    assert np.max(np.abs(plant.body_rates)) > 0.3  # the run really moved
    assert worst_q < 1e-6 and worst_w < 1e-6, (worst_q, worst_w)
    assert plant.saturated[0] == 0


def test_euler_rates_and_body_rates_are_inverse_maps():
    rng = np.random.default_rng(0)
    for _ in range(50):
        att = rng.uniform(-1.4, 1.4, 3)
        rates = rng.normal(0, 1, 3)
        back = body_to_euler_rates(att, euler_rates_to_body(att, rates))
        assert back == pytest.approx(tuple(rates), abs=1e-12)


def test_a_hover_holds_and_the_limits_are_around_hover():
    plant, af = _plant()
    for _ in range(100):
        plant.advance((0.0, 0.0, 0.0))
    assert np.max(np.abs(plant.attitude)) < 1e-12
    assert plant.rotor_speeds[0] == pytest.approx([af.hover_speed] * 4, rel=1e-9)
    lx, ly, lz = af.moment_limits()
    # Roll moment alone: each rotor moves by M/(4 c) with c = d/sqrt(2).
    room = min(af.mass * GRAVITY / 4, af.k_f * af.w_max ** 2 - af.mass * GRAVITY / 4)
    assert lx == pytest.approx(room * 4 * af.arm_length / math.sqrt(2), rel=1e-12)
    assert lz == pytest.approx(room * 4 * af.k_m / af.k_f, rel=1e-12)


def test_saturation_keeps_roll_and_pitch_and_cuts_yaw_first():
    plant, af = _plant()
    lx, _, lz = af.moment_limits()
    moment = np.array([[0.8 * lx, 0.0, 5.0 * lz]])
    f, sat = plant.allocate(moment, np.zeros((1, 3)))
    delivered = af.allocation @ f[0]
    assert sat[0]
    assert delivered[1] == pytest.approx(0.8 * lx, rel=1e-9)       # roll kept whole
    assert 0.0 < delivered[3] < 5.0 * lz                           # yaw cut
    assert delivered[0] == pytest.approx(af.mass * GRAVITY, rel=1e-9)
    assert np.all(f[0] <= af.k_f * af.w_max ** 2 * (1 + 1e-12))


def test_a_lost_rotor_fraction_costs_thrust_and_a_stuck_rotor_holds_its_speed():
    plant, af = _plant()
    plant.rotor_fault = RotorFault(loss=(0.3, 0, 0, 0), onset=0.0)
    plant.advance((0.0, 0.0, 0.0))
    assert plant.applied_moment[0, 0] < 0.0  # rotor 1 (front left) weaker: rolls right
    stuck, _ = _plant()
    stuck.rotor_fault = RotorFault(stuck=(False, True, False, False), stuck_speed=200.0,
                                   onset=0.0)
    for _ in range(20):
        stuck.advance((0.0, 0.0, 0.0))
    assert stuck.rotor_speeds[0, 1] == pytest.approx(200.0, rel=1e-3)


@pytest.mark.parametrize('change,match', [
    ({'inertia': (-1e-3, 3e-3, 7e-3, 0, 0, 0)}, 'model.ixx'),
    ({'inertia': (1e-3, 1e-3, 7e-3, 5e-3, 0, 0)}, 'positive definite'),
    ({'w_max': 0.0}, 'rotor.w_max'),
    ({'w_min': 1600.0}, 'rotor.w_max: expected above rotor.w_min'),
    ({'w_max': 400.0}, 'cannot hold hover'),
    ({'motor_time_constant': -0.01}, 'model.motor_time_constant'),
    ({'geometry': 'h'}, 'airframe.geometry'),
])
def test_non_physical_airframes_fail_with_the_field_named(change, match):
    with pytest.raises(ParameterError, match=match):
        Airframe(**{**HUMMINGBIRD, **change})


@pytest.mark.parametrize('tau,parts', [
    (0.0, ()), (0.03, ()), (0.03, ('fault', 'disturbance')), (0.0, ('rotor', 'fault')),
    (0.03, ('rotor', 'disturbance')), (0.03, ('d2_only',)), (0.0, ('step', 'fault'))])
def test_the_single_run_fast_path_equals_the_general_path_to_1e12(tau, parts):
    from dtdo_attitude.sim.disturbances import SinusoidalDisturbance, StepTorqueDisturbance
    from dtdo_attitude.sim.faults import AdditiveFault

    plants = []
    for _ in range(2):
        plant, af = _plant(motor_time_constant=tau)
        if 'fault' in parts:
            plant.fault = AdditiveFault(magnitude=(0.02, -0.01, 0.003), onset=0.1,
                                        time_constant=0.05)
        if 'disturbance' in parts:  # the paper's sines (one run: a float path of its own)
            plant.disturbance = SinusoidalDisturbance(amplitudes=(0.2, 0.1))
        if 'd2_only' in parts:
            plant.disturbance = SinusoidalDisturbance(amplitudes=(0.2, 0.1), d1_enabled=False)
        if 'step' in parts:  # any other disturbance: the array path
            plant.disturbance = StepTorqueDisturbance(magnitude=(0.01, -0.02, 0.005),
                                                      beta=plant.beta, onset=0.15)
        if 'rotor' in parts:
            plant.rotor_fault = RotorFault(loss=(0.3, 0, 0, 0), stuck=(False, False, True, False),
                                           stuck_speed=900.0, onset=0.2055)  # mid-command
        plants.append(plant)
    fast, general = plants
    general._hold = general._hold_general
    lx, ly, lz = af.moment_limits()
    for k in range(400):  # 1 ms physics steps, a new command every 10, some saturating
        if k % 10 == 0:
            u = (1.3 * lx * math.sin(0.05 * k) / af.arm_length,
                 0.4 * ly * math.cos(0.03 * k) / af.arm_length, 2.0 * lz * math.sin(0.02 * k))
        for plant in (fast, general):
            plant.advance(u, 1.0e-3 + 3e-7 * (k % 3))
    for name in ('quaternion', 'body_rates', 'rotor_speeds', 'attitude', 'rates',
                 'applied_moment', 'last_disturbance'):
        assert np.max(np.abs(getattr(fast, name) - getattr(general, name))) < 1e-12, name
    assert fast.saturated[0] == general.saturated[0] > 0
    assert fast.time == pytest.approx(general.time, abs=1e-15)
    assert np.max(np.abs(fast.body_rates)) > 0.1


def test_a_plant_never_read_between_steps_follows_the_same_unwrapped_attitude():
    # A 1 kHz plant keeps its state in floats between calls and builds the arrays when read.
    # Read every step or only at the end, the trajectory is the same, and the Euler angles
    # still unwrap: a 30 rad/s yaw spin turns 30 rad in 1 s, not 30 mod 2 pi.
    plants = [_plant()[0] for _ in range(2)]
    for plant in plants:
        plant.reset(rates=(0.0, 0.0, 30.0))
    lazy, read = plants
    for k in range(1000):
        u = (1e-3, -1e-3, 0.0)  # held: the mixer (which reads the attitude) mixes it once
        lazy.advance(u, 1e-3)
        read.advance(u, 1e-3)
        assert read.attitude.shape == (1, 3)  # built each step
        if k % 97 == 0:
            assert lazy.latest() == (tuple(read.quaternion[0]), tuple(read.body_rates[0]))
    assert lazy.attitude[0, 2] == pytest.approx(30.0, abs=0.5)
    for name in ('quaternion', 'body_rates', 'rotor_speeds', 'attitude', 'rates',
                 'applied_moment', 'last_disturbance'):
        assert np.max(np.abs(getattr(lazy, name) - getattr(read, name))) < 1e-12, name


def test_the_single_run_mixer_equals_the_vectorised_one():
    plant, af = _plant()
    lx, ly, lz = af.moment_limits()
    rng = np.random.default_rng(7)
    for _ in range(300):  # inside and far outside the limits, level and tilted
        moment = rng.normal(0.0, 1.0, 3) * np.array([lx, ly, lz]) * rng.choice([0.3, 1.0, 4.0])
        att = rng.uniform(-1.5, 1.5, 3) * rng.choice([0.0, 1.0])
        f, sat = plant.allocate(moment[None, :], att[None, :])
        f1, sat1 = plant._allocate_one(tuple(moment), att[0], att[1])
        assert f1 == pytest.approx(f[0].tolist(), rel=1e-12, abs=1e-15)
        assert sat1 == bool(sat[0])


def test_a_full_collective_demand_keeps_roll_authority_by_lowering_thrust():
    # Upside down the hover demand m g / (cos roll cos pitch) exceeds every rotor's limit;
    # PX4 (air-mode off) lowers the collective so that roll and pitch keep their authority.
    plant, af = _plant(w_max=800.0)  # thrust/weight 2.9: the 3.3 m g demand saturates
    lx, _, _ = af.moment_limits()
    f, sat = plant.allocate(np.array([[0.5 * lx, 0.0, 0.0]]), np.array([[3.0, 0.0, 0.0]]))
    delivered = af.allocation @ f[0]
    assert sat[0]
    assert delivered[1] == pytest.approx(0.5 * lx, rel=1e-9)        # the roll moment, whole
    assert delivered[0] < af.mass * GRAVITY / 0.3                    # the collective, lowered
    assert np.max(f[0]) == pytest.approx(af.k_f * af.w_max ** 2, rel=1e-12)


_ANGLE = st.floats(-7.0, 7.0)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
    lambda v: sum(c * c for c in v) > 1e-3), st.tuples(_ANGLE, _ANGLE, _ANGLE))
def test_euler_extraction_for_runs_is_the_one_run_rule(v, prediction):
    q = np.array(v) / np.linalg.norm(v)
    got = euler_nearest_array(q[None], np.array([prediction]))[0]
    assert got == pytest.approx(euler_nearest(tuple(q.tolist()), prediction), abs=1e-9)


@pytest.mark.parametrize('pitch', [math.pi / 2, -math.pi / 2])
def test_euler_extraction_for_runs_keeps_the_prediction_split_at_gimbal_lock(pitch):
    true = [(0.4, pitch, -0.3), (-1.0, pitch, 2.0), (6.5, pitch, 0.1)]
    q = np.array([quaternion_from_euler(*t) for t in true])
    q[:, :] = q / np.linalg.norm(q, axis=1, keepdims=True)
    got = euler_nearest_array(q, np.array(true))
    for row, one, t in zip(got, q, true):
        assert row == pytest.approx(euler_nearest(tuple(one.tolist()), t), abs=1e-9)
        assert row == pytest.approx(t, abs=1e-6)
