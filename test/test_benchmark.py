"""BENCHMARKS.md is generated from the code: re-render and re-simulate checks, protocol rules."""

import dataclasses
import json
import math
import os

import numpy as np
import pytest

from dtdo_attitude.bench import benchmark as bm
from dtdo_attitude.sim.batch import Conditions

pytestmark = pytest.mark.slow  # whole flights and tuning runs: make test, not test-fast

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope='module')
def results():
    with open(os.path.join(ROOT, 'benchmarks', 'results.json'), encoding='utf-8') as fh:
        return json.load(fh)


def test_benchmarks_md_is_exactly_the_rendering_of_the_results(results):
    text = open(os.path.join(ROOT, 'BENCHMARKS.md'), encoding='utf-8').read()
    assert text == bm.render_markdown(results, list(bm.PLOTS))
    assert all(os.path.getsize(os.path.join(ROOT, p)) > 10_000 for p in bm.PLOTS)


def test_every_kept_twin_is_measured_and_pays_on_one_run(results):
    # A twin stays only where BENCHMARKS.md shows it pays (issue: one kernel per concept).
    twins = results['twins']
    assert set(twins) == {'euler', 'mixer', 'hold'}
    for name, row in twins.items():
        assert row['one_run_us'] * 1.5 < row['array_one_run_us'], name
        assert row['array_per_run_us'] < row['one_run_us'], name  # the batch needs the array


def test_shipped_tuned_gains_are_the_benchmark_results(results):
    assert bm.tuned_gains() == {k: v['gains'] for k, v in results['tuned'].items()}


@pytest.mark.parametrize('name', ['dtdo_q', 'pid', 'indi'])
def test_recorded_test_figures_are_what_the_code_computes(results, name):
    cases = [c for c in bm.test_set() if c.name in ('paper_fault', 'delay_50pct',
                                                    'airframe_px4_sih')]
    rows = bm._rows(name, results['tuned'][name]['gains'], cases, results['protocol']['seed'])
    for case in cases:
        recorded = results['table'][name][case.name]
        assert rows[case.name]['rms'] == pytest.approx(recorded['rms'], rel=1e-6)
        assert rows[case.name]['peak_command'] == pytest.approx(recorded['peak_command'],
                                                                rel=1e-6)


@pytest.mark.parametrize('name', ['dtdo_q', 'indi'])
def test_recorded_training_objective_is_the_worst_case_over_the_training_set(results, name):
    # Admissible ones only: a run that sits on the command limit is chaotic in the last bits,
    # so a candidate's figure there moves (1.5% measured) with the size of its tuning batch.
    tu = results['tuned'][name]
    assert tu['admissible']
    one = {k: np.array([v]) for k, v in tu['gains'].items()}
    score = bm.score_candidates(name, one, bm.training_set(), results['protocol']['seed'])[0]
    assert score == pytest.approx(tu['objective'], rel=1e-6)
    worst = max(r['rms'] for r in results['training'][name].values())
    assert worst >= tu['objective']  # worst axis >= mean over axes, in the worst scenario


def test_every_controller_gets_the_same_budget(results):
    budgets = {results['tuned'][n]['evaluations'] for n in bm.CONTROLLERS}
    assert budgets == {sum(results['protocol']['budget'])}  # exact: counts of evaluations


def test_the_test_set_is_held_out_from_tuning():
    train, test = bm.training_set(), bm.test_set()
    assert not {c.name for c in train} & {c.name for c in test}
    assert all(math.isinf(c.cond.fault_onset[0]) for c in train)  # tuning sees no fault
    assert max(c.cond.delay[0] for c in train) < min(
        c.cond.delay[0] for c in test if c.cond.delay[0] > 0)
    names = {c.name for c in test}
    assert {f'airframe_{a}' for a in bm.airframe_names()} <= names
    assert {'paper_fault', 'torque_step', 'loss_50_roll', 'noise_1mrad', 'delay_50pct',
            'inertia_+30pct', 'rotor_loss_30'} <= names


def test_a_candidate_flying_on_the_command_limit_is_rejected():
    nominal = dataclasses.replace(bm.training_set()[0], duration=3.0)
    # PID with a huge rate gain chatters on the limit; the default one does not.
    gains = {'kp_att': np.array([6.0, 6.0]), 'kp_rate': np.array([25.0, 5000.0])}
    strict = bm.score_candidates('pid', gains, [nominal])
    loose = bm.score_candidates('pid', gains, [nominal], allow_saturation=True)
    assert np.isfinite(strict[0]) and math.isinf(strict[1])
    assert np.isfinite(loose).all()


def test_tuning_is_deterministic_for_a_seed():
    cases = [dataclasses.replace(bm.training_set()[0], duration=3.0)]
    a = bm.tune('ladrc', budget=(6, 3), cases=cases)
    b = bm.tune('ladrc', budget=(6, 3), cases=cases)
    assert a == b and a[3] and a[2] == 9


def test_dtdo_candidates_are_screened_by_the_analysis_before_simulating():
    gains = {'a1': np.array([-0.85, 0.5]), 'zeta': np.array([-0.85, 0.5])}
    assert bm.feasible('dtdo', gains, bm.training_set()).tolist() == [True, False]
    assert bm.feasible('pid', {'kp_att': np.ones(2)}).all()


def test_goals_name_the_best_variant_and_every_fault_scenario(results):
    texts = [t for t, _ in bm.goals(results)]
    best = bm.best_variant(results)
    assert best in bm.DTDO_VARIANTS
    for s in ('paper_fault', 'torque_step', 'rotor_loss_30', 'airframe_crazyflie'):
        assert any(t.startswith(f'{s}: {best}') for t in texts)


def test_monte_carlo_conditions_run_on_the_paper_model():
    cond = Conditions.nominal(2, fault_onset=np.inf)
    res = bm.evaluate('pid', {'kp_att': np.array([6.0, 8.0])}, cond)
    assert res.rms_pre.shape == (2, 3) and not res.diverged.any()
