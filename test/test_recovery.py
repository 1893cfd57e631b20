"""
Tests of the recovery mode: a tumbling vehicle is flown back, then the DTDO restarts.

The scenario is the soak's loss: a rigid-body airframe holds (0.1, -0.1, 0.05)
rad under an additive moment fault, the Imu goes quiet (the controller flies its
prediction, then, stale, commands zero torque) and the fault tumbles the
vehicle; then the Imu comes back. The loop is the node's own tick
(:class:`~dtdo_attitude.live.control_loop.ControlLoop`), flown offline by
:func:`~dtdo_attitude.bench.liveloop.fly` with a 250 Hz Imu.
"""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dtdo_attitude.bench.liveloop import fly
from dtdo_attitude.core.euler import quaternion_from_euler
from dtdo_attitude.core.exceptions import ParameterError
from dtdo_attitude.core.recovery import (RecoveryController, RecoveryGains, RecoverySupervisor,
                                         error_angle, quaternion_error)
from dtdo_attitude.live.control_loop import LoopOptions
from dtdo_attitude.params import scenario as sc
from dtdo_attitude.params.nodes import controller_defaults
from dtdo_attitude.sim.rigid_body import RigidBodyPlant
from dtdo_attitude.sim.sensor import TimingSpec

HOLD = (0.1, -0.1, 0.05)
Q_REF = quaternion_from_euler(*HOLD)


def _vehicle(airframe):
    values = controller_defaults()
    values.update(sc.load_airframe(airframe))
    values = sc.resolve(values)
    model, gains = sc.build_core(values)
    return values, model, gains


def _gap_run(airframe, gap, fault=(2 / 30, -2 / 30, 1 / 30), recovery=True, seconds=10.0,
             recovery_gains=RecoveryGains()):
    """Fly the gap scenario through the node's tick; return the error angle (rad) and the loop."""
    values = sc.load_airframe(airframe)
    values.update({'reference.type': 'hold', 'reference.amplitude': list(HOLD),
                   'fault.type': 'additive', 'fault.relative': True,
                   'fault.magnitude': list(fault), 'fault.onset_time': 0.0,
                   'fault.time_constant': 0.3, 'initial.attitude': list(HOLD),
                   'disturbance.enabled': False, 'duration': seconds})
    scenario = sc.from_values({**controller_defaults(), **values})
    options = LoopOptions(recovery_enabled=recovery, recovery=recovery_gains)
    flight = fly(scenario, TimingSpec(rate=250.0), options, gaps=[(2.0, gap)])
    return flight.error_angle(Q_REF), flight.loop


def test_error_quaternion_matches_scipy_and_takes_the_short_way():
    rng = np.random.default_rng(4)
    for _ in range(50):
        q, q_ref = Rotation.random(random_state=rng), Rotation.random(random_state=rng)
        want = (q_ref.inv() * q).as_quat()
        want = want if want[3] >= 0 else -want
        got = quaternion_error(tuple(q.as_quat()), tuple(q_ref.as_quat()))
        assert got == pytest.approx(tuple(want), abs=1e-12)
        assert got[3] >= 0.0
        assert error_angle(tuple(q.as_quat()), tuple(q_ref.as_quat())) == pytest.approx(
            (q_ref.inv() * q).magnitude(), abs=1e-9)


@pytest.mark.parametrize('change,match', [
    ({'enter_angle': -1.0}, 'recovery.enter_angle'),
    ({'exit_angle': 1.5}, 'recovery.exit_angle: expected below recovery.enter_angle'),
    ({'exit_rate': 20.0}, 'recovery.exit_rate: expected below recovery.enter_rate'),
    ({'rate_gain': -1.0}, 'recovery.rate_gain'),
    ({'integrator_fraction': 1.5}, r'recovery.integrator_fraction: expected a value in \[0, 1\]'),
])
def test_bad_recovery_gains_fail_with_the_field_named(change, match):
    with pytest.raises(ParameterError, match=match):
        RecoveryGains(**change)


def test_the_rate_gain_follows_the_motor_lag_and_the_sample_period():
    _, cf, gains = _vehicle('crazyflie')          # 72 ms motors
    assert RecoveryController(cf, gains.command_limit).rate_gain == pytest.approx(0.8 / 0.072)
    _, paper, gains = _vehicle('paper')           # instant: 0.25 / T0
    assert RecoveryController(paper, gains.command_limit).rate_gain == pytest.approx(25.0)


def test_recovery_damps_a_spin_and_holds_the_reference_on_the_rigid_body():
    values, model, gains = _vehicle('px4_sih')
    plant = RigidBodyPlant(model, sc.airframe_of(values, model))
    plant.reset(attitude=(2.5, 0.3, -1.0), rates=(12.0, -6.0, 4.0))
    rec = RecoveryController(model, gains.command_limit)
    for _ in range(300):
        u = rec.update(tuple(plant.quaternion[0]), tuple(plant.body_rates[0]), Q_REF)
        assert all(abs(u[j]) <= gains.command_limit[j] for j in range(3))
        plant.advance(u)
    assert error_angle(tuple(plant.quaternion[0]), Q_REF) < 1e-3
    assert np.max(np.abs(plant.body_rates[0])) < 1e-2


# Gaps after which the Euler law alone (recovery off) was measured to stay lost, 3 s after
# the gap and later: the vehicle settles upside down or keeps tumbling.
LOST_WITHOUT = {'px4_sih': (0.9, 1.1), 'crazyflie': (0.6, 1.0), 'hummingbird': (0.8, 1.5)}


@pytest.mark.parametrize('airframe', sorted(LOST_WITHOUT))
def test_after_imu_gaps_with_a_fault_acting_the_vehicle_rejoins_the_reference(airframe):
    worst = 0.0
    for gap in (0.03, 0.45, 1.5) + LOST_WITHOUT[airframe]:
        errors, loop = _gap_run(airframe, gap)
        back = int(round((2.0 + gap) / 0.01))
        late = np.nonzero(errors[back:] > 0.05)[0]
        worst = max(worst, 0.0 if len(late) == 0 else (late[-1] + 1) * 0.01)
        assert errors[-200:].max() < 1e-3, (gap, errors[-200:].max())  # the DTDO holds it
        assert loop.recovery.engagements >= 1 or gap < 0.5
    # Measured: px4_sih 1.2 s, crazyflie (72 ms motors) 2.4 s, hummingbird 0.9 s at most.
    assert worst < 4.0, worst


@pytest.mark.parametrize('airframe', sorted(LOST_WITHOUT))
def test_without_recovery_the_euler_law_loses_the_tumbling_vehicle(airframe):
    # The failure the recovery mode fixes (the soak's loss), reproduced offline.
    for gap in LOST_WITHOUT[airframe]:
        errors, _ = _gap_run(airframe, gap, recovery=False, seconds=12.0)
        assert errors[-300:].max() > 0.5, gap


def test_the_rate_integrator_removes_the_steady_spin_a_fault_leaves():
    # Without it (integrator_fraction 0) the damping balances a 6.7% fault at a spin.
    errors, loop = _gap_run('crazyflie', 0.3, seconds=8.0,
                            recovery_gains=RecoveryGains(integrator_fraction=0.0))
    assert loop.recovery.engaged and errors[-100:].max() > 0.2
    errors, loop = _gap_run('crazyflie', 0.3, seconds=8.0)
    assert not loop.recovery.engaged and errors[-100:].max() < 1e-3


def test_the_supervisor_engages_with_hysteresis_and_hands_back_once():
    _, model, gains = _vehicle('px4_sih')
    sup = RecoverySupervisor(RecoveryController(model, gains.command_limit))
    level = quaternion_from_euler(0.0, 0.0, 0.0)
    assert sup.step(level, (0.0, 0.0, 0.0), level) is None and not sup.engaged
    assert sup.step(level, (0.0, 0.0, 11.0), level) is not None and sup.engagements == 1
    assert sup.step(level, (0.0, 0.0, 5.0), level) is not None      # between the thresholds
    tilted = quaternion_from_euler(0.5, 0.0, 0.0)
    assert sup.step(tilted, (0.0, 0.0, 0.5), level) is not None     # rate low, angle not
    assert sup.step(level, (0.0, 0.0, 0.5), level) is None and sup.handed_back
    assert sup.step(level, (0.0, 0.0, 0.5), level) is None and not sup.handed_back
    assert sup.ticks == 3 and sup.engagements == 1
    assert math.isclose(sup.status.rate_norm, 0.5)
