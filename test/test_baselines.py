"""Tests of the batched controllers: DTDO equivalence and every baseline flying."""

import numpy as np
import pytest

from dtdo_attitude.params import scenario as sc
from dtdo_attitude.bench.baselines import CONTROLLERS, BatchDtdo, ScalarAdapter, make
from dtdo_attitude.sim.batch import Conditions, simulate_batch
from dtdo_attitude.core.exceptions import ParameterError
from dtdo_attitude.core.model import QuadModel
from dtdo_attitude.sim.simulate import simulate


def test_batched_dtdo_equals_the_core_controller_to_1e12():
    scen = sc.load('paper', {'plant': 'continuous', 'discretization': 'zoh', 'a1': -0.6,
                             'zeta': -0.4, 'duration': 12.0})
    core = simulate(scen)
    adapter = ScalarAdapter(BatchDtdo(scen.model, a1=-0.6, zeta=-0.4), scen.model)
    batched = simulate(scen, controller=adapter)
    assert np.max(np.abs(core.command - batched.command)) < 1e-9
    assert np.max(np.abs(core.tracking_error - batched.tracking_error)) < 1e-12


@pytest.mark.parametrize('name', CONTROLLERS)
def test_every_controller_on_its_default_gains_tracks_the_nominal_scenario(name):
    m = QuadModel()
    res = simulate_batch(make(name, m), m, Conditions.nominal(1, fault_onset=np.inf), 15.0)
    assert not res.diverged[0]
    assert np.max(res.rms_pre) < 5e-2


def test_unknown_controller_is_named():
    with pytest.raises(ParameterError, match="controller: expected one of .*got 'lqr'"):
        make('lqr', QuadModel())


def test_pid_anti_windup_stops_integrating_into_saturation():
    m = QuadModel()
    pid = make('pid', m, {'ki_rate': 100.0}, command_limit=1.0)
    pid.reset(1)
    ref = np.zeros((3, 1, 3))
    ref[:, 0, 0] = 1.0  # large step: the roll command saturates
    for _ in range(50):
        u = np.clip(pid.update(np.zeros((1, 3)), np.zeros((1, 3)), ref, np.zeros((3, 1, 3))),
                    -1, 1)
        pid.applied(u)
    frozen = pid.integ[0, 0]
    for _ in range(50):
        pid.update(np.zeros((1, 3)), np.zeros((1, 3)), ref, np.zeros((3, 1, 3)))
        pid.applied(np.clip(u, -1, 1))
    assert pid.integ[0, 0] == frozen  # no further growth while saturated


def test_gains_can_differ_per_run_in_one_batch():
    m = QuadModel()
    ctrl = make('ladrc', m, {'omega_c': np.array([5.0, 20.0]), 'omega_o': np.array([30., 30.])})
    res = simulate_batch(ctrl, m, Conditions.nominal(2, fault_onset=np.inf), 8.0)
    assert res.rms_pre[1].max() < res.rms_pre[0].max()  # faster controller tracks better
