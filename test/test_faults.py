"""Tests of the actuator faults, one vehicle and broadcast over runs."""

import math

import numpy as np
import pytest

from dtdo_attitude.core.exceptions import ParameterError
from dtdo_attitude.sim.faults import (AdditiveFault, FaultChain, LossOfEffectiveness,
                                      NoFault, StuckActuator)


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
    assert b[2] == pytest.approx(np.array([1, 2, 3]) * (1 - math.exp(-1.0)), rel=1e-14)


def test_additive_fault_per_run_onsets_and_steps():
    f = AdditiveFault([[1, 0, 0], [2, 0, 0], [3, 0, 0]], onset=[0.0, 1.0, np.inf],
                      time_constant=[0.0, 0.0, 1.0])
    b = f.bias(np.array([[0.5, 0.5, 0.5], [2.0, 2.0, 2.0]]))   # (times, runs)
    assert b[0, :, 0] == pytest.approx([1.0, 0.0, 0.0])
    assert b[1, :, 0] == pytest.approx([1.0, 2.0, 0.0])       # onset inf: never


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


def test_chain_applies_each_runs_own_fault():
    chain = FaultChain((AdditiveFault([[1, 1, 1], [0, 0, 0]], [0.0, np.inf], 0.0),
                        LossOfEffectiveness([[0, 0, 0], [0.5, 0.5, 0.5]], [np.inf, 0.0])))
    out = chain.effective(np.full((2, 3), 2.0), np.array([1.0, 1.0]))
    assert out[0] == pytest.approx((3, 3, 3)) and out[1] == pytest.approx((1, 1, 1))
    assert chain.onset.tolist() == [0.0, 0.0]
    assert NoFault().effective((1, 2, 3), np.zeros(4)).shape == (4, 3)


@pytest.mark.parametrize('make,match', [
    (lambda: LossOfEffectiveness((1.5, 0, 0)), r'fault.magnitude \(loss fraction\)'),
    (lambda: AdditiveFault(time_constant=-1.0), 'fault.time_constant'),
    (lambda: AdditiveFault(onset=math.nan), 'fault.onset_time'),
    (lambda: AdditiveFault(magnitude=(math.inf, 0, 0)), 'fault.magnitude'),
])
def test_bad_fault_settings_are_named(make, match):
    with pytest.raises(ParameterError, match=match):
        make()
