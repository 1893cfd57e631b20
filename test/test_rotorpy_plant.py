"""
RotorPy's ``Multirotor`` as the plant: its own step, our rigid body, the tick offline and live.

The plant is someone else's physics (rotorpy 3.0.0, pinned): RotorPy's state
derivative and allocation, RotorPy's crazyflie parameters with its rotor drag.
Errors are the plant's truth against the reference, never the controller's view.
"""

import math
import os

import numpy as np
import pytest

from dtdo_attitude.bench.liveloop import fly
from dtdo_attitude.core.exceptions import DtdoError
from dtdo_attitude.params import scenario as sc
from dtdo_attitude.sim import build
from dtdo_attitude.sim.sensor import TimingSpec

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GOAL = (1e-3, 2e-3)  # post-fault RMS roll/pitch, yaw (rad), from 1 s after the onset


def _scenario(vehicle='crazyflie', **changes):
    return sc.load('airframe', {'plant': 'rotorpy', 'rotorpy.vehicle': vehicle,
                                'duration': 9.0, **changes}, 'crazyflie')


def _commands(k):
    """U of the crazyflie (control units) that turn it a few tenths of a rad in 1 s."""
    t = k * 1e-3
    return (1.5e-3 * math.sin(5.0 * t), -1.5e-3 * math.cos(7.0 * t), 2e-5 * math.sin(3.0 * t))


def test_our_rk4_on_rotorpys_derivative_is_rotorpys_own_step():
    import rotorpy.vehicles.multirotor as rp

    plant = build.plant(_scenario())
    peer = rp.Multirotor(plant.params, control_abstraction='cmd_ctbm', aero=True,
                         integrator_kwargs={'method': 'DOP853', 'rtol': 1e-11, 'atol': 1e-12})
    state = rp.Multirotor._unpack_state(plant._s.copy())
    for k in range(1000):  # 1 s of 1 ms commands, rotor drag on
        u = _commands(k)
        roll, pitch = plant.attitude[0, :2]
        thrust = plant.mass * peer.g / max(math.cos(roll) * math.cos(pitch), 0.3)
        moment = np.array(plant.model.torque(u))
        plant.advance(u, 1e-3)
        state = peer.step(state, {'cmd_thrust': thrust, 'cmd_moment': moment}, 1e-3)
    q, w = plant.latest()
    sign = np.sign(state['q'][3] * q[3])
    assert np.max(np.abs(w)) > 0.1  # it really moved
    assert np.max(np.abs(sign * state['q'] - q)) < 1e-7
    assert np.max(np.abs(state['w'] - w)) < 1e-6


def test_without_drag_rotorpys_dynamics_are_our_rigid_body():
    s_peer, s_ours = _scenario(''), sc.load('airframe', {'duration': 9.0}, 'crazyflie')
    peer, ours = build.plant(s_peer), build.plant(s_ours)
    for k in range(1000):  # inside the rotor limits, where the two mixers agree
        u = _commands(k)
        peer.advance(u, 1e-3)
        ours.advance(u, 1e-3)
    (qp, wp), (qo, wo) = peer.latest(), ours.latest()
    assert ours.saturated[0] == 0 and np.max(np.abs(wo)) > 0.05
    assert np.max(np.abs(np.array(qp) - np.array(qo))) < 1e-6
    assert np.max(np.abs(np.array(wp) - np.array(wo))) < 1e-5


@pytest.mark.parametrize('rate', [1000.0, 100.0])
def test_the_tick_flies_rotorpys_crazyflie_with_the_fault(rate):
    # The node's tick (ControlLoop) offline, its Imu asynchronous with jitter of one period.
    s = _scenario()
    res = fly(s, TimingSpec(rate=rate, jitter=1.0 / rate), seed=3)
    rms = res.rms_after(s.fault_time + 1.0)
    assert not res.diverged
    assert np.all(rms[:2] <= GOAL[0]) and rms[2] <= GOAL[1], rms


@pytest.mark.parametrize('changes, match', [
    ({'rotorpy.vehicle': 'x500'}, "rotorpy.vehicle: expected one of '' \\(empty\\), crazyflie"),
    ({'disturbance.enabled': True, 'disturbance.d1': True}, 'disturbance.d1'),
])
def test_what_rotorpy_cannot_fly_is_refused_with_the_parameter_named(changes, match):
    with pytest.raises(DtdoError, match=match):
        build.plant(sc.load('airframe', {'plant': 'rotorpy', **changes}, 'crazyflie'))


def _fly_topics(plant_args, **kwargs):
    """Fly RotorPy's crazyflie behind the topics; return the post-fault RMS from the truth."""
    from dtdo_attitude.ros.ros_bench import AIRFRAME_FAULT, fly_stack

    path = os.path.join(ROOT, 'config', 'airframes', 'crazyflie.yaml')
    plant = ('--params-file', path, *AIRFRAME_FAULT, '-p', 'plant:=rotorpy', '-p',
             'lockstep_timeout:=10.0',  # every period waits for its command, whatever the load
             '-p', 'rotorpy.vehicle:=crazyflie', *plant_args)
    res = fly_stack(190 + os.getpid() % 20, plant, ('--params-file', path), **kwargs)
    assert res['fault_seen'], 'the plant never reached its fault'
    e = res['error'][res['since_fault'] >= 1.0]
    assert len(e) >= 450 and np.all(np.isfinite(e))  # 5 s of 100 Hz truth after the fault
    assert res['exit_codes'] == [0, 0, 0]
    return np.sqrt(np.mean(e * e, axis=0))


@pytest.mark.parametrize('rate', ['1000.0', '100.0'])
def test_rotorpy_behind_the_topics_in_lockstep_at_1_khz_and_100_hz(rate):
    # quad_plant_sim runs RotorPy's crazyflie (drag included), its own process; the controller
    # reads the crazyflie file (physics only, gains auto) in another, the reference in a third.
    # On simulated time: the plant publishes /clock and waits for each period's command, so
    # RotorPy steps every 1 ms however long its derivative takes (0.35-0.45 ms a call here,
    # 1.6 ms a step: RotorPy in Python cannot be a 1 kHz real-time plant on this machine).
    rms = _fly_topics(('-p', f'imu_rate:={rate}'), seconds=90.0, sim_time=True,
                      after_fault=6.0)
    # Lockstep waits for each period's command, but the tick still takes the samples that
    # have arrived: on a loaded machine (the whole suite) 1 kHz measured 1.25e-3 and 1.45e-3
    # roll, alone 0.5e-3 (offline, test above: 0.44e-3). Twice the offline goal, not more.
    assert np.all(rms[:2] <= 2 * GOAL[0]) and rms[2] <= 2 * GOAL[1], rms
