"""Tests of disturbances, faults and sensor noise."""

import math

import numpy as np
import pytest

from dtdo_attitude.disturbances import (AdditiveFault, LossOfEffectiveness, SensorNoise,
                                        SinusoidalDisturbance, StuckActuator)
from dtdo_attitude.exceptions import ParameterError


def test_paper_disturbance_values():
    d = SinusoidalDisturbance()
    t = np.array([0.05, 0.3])
    expect = 0.002 * np.sin(np.pi * t) + 0.002 * np.sin(10 * np.pi * t)
    assert d.d1(t)[:, 1] == pytest.approx(expect)
    assert d.d2(t)[:, 2] == pytest.approx(expect)
    assert not np.any(SinusoidalDisturbance(d2_enabled=False).d2(t))


def test_additive_fault_discrete_form_equals_paper_recursion():
    f = AdditiveFault((5.0, 5.0, 5.0), 10.0, 1.0, period=0.01)
    mu, k0 = 0.0, 1000
    for k in range(k0, k0 + 300):
        assert f.bias(np.array([k * 0.01]))[0, 0] == pytest.approx(mu, abs=1e-12)
        mu = mu + 0.01 * (-mu + 5.0)


def test_additive_fault_continuous_form_is_first_order():
    f = AdditiveFault((1.0, 2.0, 3.0), 1.0, 0.5)
    b = f.bias(np.array([0.5, 1.0, 1.5]))
    assert b[0] == pytest.approx((0, 0, 0))
    assert b[2] == pytest.approx(np.array([1, 2, 3]) * (1 - math.exp(-1.0)))


def test_loss_of_effectiveness_scales_the_input_after_onset():
    f = LossOfEffectiveness((0.5, 0.0, 0.25), 1.0)
    out = f.effective((2.0, 2.0, 2.0), np.array([0.5, 1.0]))
    assert out[0] == pytest.approx((2, 2, 2))
    assert out[1] == pytest.approx((1.0, 2.0, 1.5))


def test_stuck_actuator_holds_its_value():
    f = StuckActuator((0.7, 0, 0), (True, False, False), 1.0)
    out = f.effective((2.0, 3.0, 4.0), np.array([0.0, 2.0]))
    assert out[0] == pytest.approx((2, 3, 4))
    assert out[1] == pytest.approx((0.7, 3, 4))


def test_noise_is_seeded_by_the_caller():
    a = SensorNoise(1e-3, 1e-2, np.random.default_rng(3))
    b = SensorNoise(1e-3, 1e-2, np.random.default_rng(3))
    assert a.sample() == b.sample()
    assert SensorNoise().sample() == ((0, 0, 0), (0, 0, 0))


@pytest.mark.parametrize('make,match', [
    (lambda: LossOfEffectiveness((1.5, 0, 0)), r'fault.magnitude \(loss fraction\)'),
    (lambda: AdditiveFault(time_constant=-1.0), 'fault.time_constant'),
    (lambda: AdditiveFault(onset=math.nan), 'fault.onset_time'),
    (lambda: SensorNoise(angle_std=-1.0), 'noise.angle_std'),
])
def test_bad_fault_and_noise_settings_are_named(make, match):
    with pytest.raises(ParameterError, match=match):
        make()
