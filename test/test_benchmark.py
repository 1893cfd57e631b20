"""BENCHMARKS.md is generated from the code: re-render and re-simulate checks."""

import json
import os

import numpy as np
import pytest

from dtdo_attitude.bench import benchmark as bm
from dtdo_attitude.sim.batch import Conditions

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope='module')
def results():
    with open(os.path.join(ROOT, 'benchmarks', 'results.json'), encoding='utf-8') as fh:
        return json.load(fh)


def test_benchmarks_md_is_exactly_the_rendering_of_the_results(results):
    text = open(os.path.join(ROOT, 'BENCHMARKS.md'), encoding='utf-8').read()
    plots = ['benchmarks/rms_by_scenario.png', 'benchmarks/paper_fault_error.png']
    assert text == bm.render_markdown(results, plots)
    assert all(os.path.getsize(os.path.join(ROOT, p)) > 10_000 for p in plots)


@pytest.mark.parametrize('name', ['dtdo', 'pid', 'indi'])
def test_recorded_figures_are_what_the_code_computes(results, name):
    scen = bm.scenarios()
    pick = [0, 6]  # paper fault and 10 % delay
    cond = Conditions.concat([scen[i][2] for i in pick])
    gains = {k: np.full(cond.n, v) for k, v in results['tuned'][name]['gains'].items()}
    res = bm.evaluate(name, gains, cond, seed=results['protocol']['seed'])
    for j, i in enumerate(pick):
        row = results['table'][name][scen[i][0]]
        assert np.max(res.rms_post[j]) == pytest.approx(row['rms'], rel=1e-9)
        assert np.max(res.peak_command[j]) == pytest.approx(row['peak_command'], rel=1e-9)


@pytest.mark.parametrize('name', ['dtdo', 'dtdo_none', 'pid', 'indi', 'ladrc'])
def test_each_controller_on_its_own_tuning_is_stable_and_tracks_nominal(results, name):
    gains = {k: np.array([v]) for k, v in results['tuned'][name]['gains'].items()}
    cond = Conditions.nominal(1, fault_onset=np.inf, noise_angle=bm.TUNING_NOISE,
                              noise_rate=10 * bm.TUNING_NOISE)
    res = bm.evaluate(name, gains, cond, duration=bm.TUNING_DURATION,
                      seed=results['protocol']['seed'])
    assert not res.diverged[0]
    assert res.rms_pre.mean() == pytest.approx(results['tuned'][name]['nominal_rms'], rel=1e-9)
    assert res.rms_pre.max() < 1e-3


def test_every_controller_gets_the_same_budget(results):
    names = ('dtdo', 'dtdo_none', 'pid', 'indi', 'ladrc')
    budgets = {results['tuned'][n]['evaluations'] for n in names}
    assert budgets == {sum(results['protocol']['budget'])}


def test_tuning_is_deterministic_for_a_seed():
    a = bm.tune('ladrc', budget=(6, 3), duration=4.0)
    b = bm.tune('ladrc', budget=(6, 3), duration=4.0)
    assert a == b
