"""BENCHMARKS.md is generated from the code: re-render and re-simulate checks, protocol rules."""

import dataclasses
import json
import math
import os

import numpy as np
import pytest

from dtdo_attitude.bench import benchmark as bm, render, sitl
from dtdo_attitude.sim.batch import Conditions

pytestmark = pytest.mark.slow  # whole flights and tuning runs: make test, not test-fast

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope='module')
def results():
    with open(os.path.join(ROOT, 'benchmarks', 'results.json'), encoding='utf-8') as fh:
        return json.load(fh)


def test_benchmarks_md_is_exactly_the_rendering_of_the_results(results):
    text = open(os.path.join(ROOT, 'BENCHMARKS.md'), encoding='utf-8').read()
    assert text == render.render_markdown(results, bm.plot_paths(), sitl.on_record(ROOT))
    assert all(os.path.getsize(os.path.join(ROOT, p)) > 10_000 for p in bm.plot_paths())


def test_every_kept_twin_is_measured_and_pays_on_one_run(results):
    # A twin stays only where BENCHMARKS.md shows it pays (issue: one kernel per concept).
    twins = results['twins']
    assert set(twins) == {'euler', 'mixer', 'hold'}
    for name, row in twins.items():
        assert row['one_run_us'] * 1.5 < row['array_one_run_us'], name
        assert row['array_per_run_us'] < row['one_run_us'], name  # the batch needs the array


def test_shipped_tuned_gains_are_the_benchmark_results(results):
    assert set(results['tuned']) == set(bm.vehicles())
    for vehicle, tuned in results['tuned'].items():
        assert bm.tuned_gains(vehicle) == {k: v['gains'] for k, v in tuned.items()}


@pytest.mark.parametrize('name,cases', [
    ('dtdo_q', ('paper_fault', 'delay_50pct', 'airframe_px4_sih')),
    ('pid', ('paper_fault', 'delay_50pct', 'airframe_px4_sih', 'px4_sih_imu_100hz')),
    ('indi', ('paper_fault', 'airframe_crazyflie')),
    ('pid_px4', ('airframe_px4_sih',)),            # the anchors, at 800 and 500 Hz
    ('pid_crazyflie', ('airframe_crazyflie',))])
def test_recorded_test_figures_are_what_the_code_computes(results, name, cases):
    chosen = [c for c in bm.test_set() if c.name in cases]
    for case in chosen:
        gains = results['tuned'][case.vehicle][name]['gains']  # the case's vehicle's gains
        row = bm._rows(name, gains, [case], results['protocol']['seed'])[case.name]
        recorded = results['table'][name][case.name]
        assert row['rms'] == pytest.approx(recorded['rms'], rel=1e-6)
        assert row['peak_command'] == pytest.approx(recorded['peak_command'], rel=1e-6)
        assert recorded['rms_seeds'][0] == pytest.approx(recorded['rms'], rel=1e-12)
        assert len(recorded['rms_seeds']) == results['protocol']['draws']


@pytest.mark.parametrize('name,vehicle', [('dtdo_q', 'paper'), ('indi', 'paper'),
                                          ('dtdo_q', 'hummingbird'), ('pid', 'paper_stream')])
def test_recorded_training_objective_is_the_worst_case_over_the_training_set(results, name,
                                                                             vehicle):
    # Admissible ones only: a run that sits on the command limit is chaotic in the last bits,
    # so a candidate's figure there moves (1.5% measured) with the size of its tuning batch.
    tu = results['tuned'][vehicle][name]
    assert tu['admissible']
    one = {k: np.array([v]) for k, v in tu['gains'].items()}
    score = bm.score_candidates(name, one, bm.training_set(vehicle),
                                results['protocol']['seed'])[0]
    assert score == pytest.approx(tu['objective'], rel=1e-6)
    worst = max(r['rms'] for r in results['training'][vehicle][name].values())
    assert worst >= tu['objective']  # worst axis >= mean over axes, in the worst scenario


def test_every_controller_gets_the_same_budget_on_every_vehicle(results):
    budgets = {results['tuned'][v][n]['evaluations'] for v in bm.vehicles()
               for n in bm.CONTROLLERS}
    assert budgets == {sum(results['protocol']['budget'])}  # exact: counts of evaluations
    for v in bm.vehicles():  # the untuned ones: the node's values and the shipped anchors
        assert all(results['tuned'][v][n]['evaluations'] == 0
                   for n in ('dtdo_default', *bm.anchors_of(v)))


@pytest.mark.parametrize('vehicle', ['paper', 'crazyflie', 'hummingbird', 'px4_sih',
                                     'paper_stream', 'crazyflie_stream', 'px4_sih_stream'])
def test_the_test_set_is_held_out_from_tuning(vehicle):
    train, test = bm.training_set(vehicle), bm.test_set()
    assert not {c.name for c in train} & {c.name for c in test}
    assert all(math.isinf(c.cond.fault_onset[0]) for c in train)  # tuning sees no fault
    assert {c.vehicle for c in train} == {vehicle}
    assert max(c.cond.delay[0] for c in train) < min(
        c.cond.delay[0] for c in test if c.cond.delay[0] > 0)
    names = {c.name for c in test}
    assert {f'airframe_{a}' for a in bm.airframe_names()} <= names
    assert {'paper_fault', 'torque_step', 'loss_50_roll', 'noise_1mrad', 'delay_50pct',
            'inertia_+30pct', 'rotor_loss_30', 'paper_fault_imu_100hz', 'px4_sih_imu_100hz',
            'crazyflie_imu_250hz', 'noise_bmi088_100hz'} <= names
    streamed = vehicle.endswith(bm.STREAM)
    # A vehicle's own target samples on the tick; its stream target through the stream its
    # test cases fly, in another realization (seed and phase) than theirs.
    assert all((c.imu is not None) == streamed for c in train)
    for case in (c for c in test if c.vehicle == vehicle and c.imu is not None):
        assert all(t.imu[0] == case.imu[0] and t.imu[1:] != case.imu[1:] for t in train)
        noise = case.cond.noise_rate[0]
        assert all(t.cond.noise_rate[0] == noise for t in train)  # exact: one bmi088_noise
    base = bm.training_set(bm.base_vehicle(vehicle))
    assert [c.cond.delay[0] for c in train] == [c.cond.delay[0] for c in base]  # exact: copies


def test_sensor_cases_measure_through_their_streams_with_the_datasheets_noise():
    cases = {c.name: c for c in bm.test_set()}
    # BMI088: 0.014 deg/s/sqrt(Hz); a rate sample at 100 Hz carries sqrt(50) of it, an
    # attitude that integrates the gyro one sample of its angle random walk.
    density = math.radians(0.014)
    assert bm.bmi088_noise(100.0) == pytest.approx((density * 0.1, density * math.sqrt(50.0)),
                                                   rel=1e-12)
    px4 = cases['px4_sih_imu_100hz']
    spec, _, start = px4.imu
    assert (spec.rate, spec.jitter, spec.drop) == (100.0, 0.009, 0.007)
    assert 0.0 < start < 0.01  # not the tick's phase
    assert px4.cond.noise_rate[0] == pytest.approx(density * math.sqrt(50.0), rel=1e-12)
    assert cases['crazyflie_imu_250hz'].imu[0].rate == 250.0
    assert set(bm.FAULT_SCENARIOS) | set(bm.NOISE_SCENARIOS) <= set(cases)


def test_a_stream_case_flies_gains_tuned_through_its_stream():
    targets = bm.vehicles()
    for case in bm.test_set():
        assert case.vehicle in targets
        assert case.vehicle.endswith(bm.STREAM) == (case.imu is not None), case.name
    assert {bm.base_vehicle(v) for v in targets} == set(targets) - {
        v for v in targets if v.endswith(bm.STREAM)}
    assert [v for v in targets if v.endswith(bm.STREAM)] == [
        'paper_stream', 'crazyflie_stream', 'px4_sih_stream']  # the vehicles with stream cases


@pytest.mark.parametrize('airframe', ['crazyflie', 'hummingbird', 'px4_sih'])
def test_the_shipped_configuration_flies_the_design_the_node_makes_with_the_airframe_file(
        airframe):
    # `controller --ros-args --params-file config/airframes/<airframe>.yaml`: the node's
    # defaults (its 3 ms model.input_delay), the file and gains: auto. The bench once flew the
    # design for the scenario file's 0 ms model: a 2 Hz Q-filter on the crazyflie, not 4, and
    # 4 Hz on the hummingbird, not 8.
    from dtdo_attitude.bench.baselines import make
    from dtdo_attitude.params import scenario as sc
    from dtdo_attitude.params.nodes import controller_defaults
    from dtdo_attitude.params.table import resolve

    values = controller_defaults()
    values.update(sc.load_airframe(airframe))
    node = sc.build_core(resolve(values))[1]
    case = next(c for c in bm.test_set() if c.airframe == airframe and c.imu is None)
    model, _, _, limit, options = bm._setting(case)
    ctrl = make('dtdo', model, bm._gains_for('dtdo_default', {}, options), limit)
    assert (ctrl.a1, ctrl.zeta) == (node.a1[0], node.zeta[0])
    assert ctrl.bandwidth == pytest.approx(node.observer_bandwidth, abs=1e-12)
    assert ctrl.gains.lag_compensation == pytest.approx(node.lag_compensation, abs=1e-12)
    assert node.observer_bandwidth == {'crazyflie': 4.0, 'hummingbird': 4.0,
                                       'px4_sih': 4.0}[airframe]


def test_every_test_case_is_flown_by_its_vehicles_anchors_only(results):
    t = results['table']
    for scen, _, vehicle in results['scenarios']:
        for anchor in bm.ANCHORS:
            assert (scen in t[anchor]) == (anchor in bm.anchors_of(vehicle)), (scen, anchor)
    assert bm.anchors_of('px4_sih') == ['pid_px4']
    assert bm.anchors_of('crazyflie') == ['pid_crazyflie']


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
    assert any(t.startswith('paper_fault: the tuned pid') for t in texts)
    # The anchors compete where they fly: px4_sih's best baseline is taken over pid_px4 too.
    assert 'pid_px4' in bm._opponents(results, 'rotor_loss_30')
    assert 'pid_px4' not in bm._opponents(results, 'airframe_crazyflie')


def test_a_ratios_spread_is_taken_over_the_noise_draws():
    table = {'dtdo_default': {'s': {'rms': 1.0, 'rms_seeds': [1.0, 2.0]}},
             'pid': {'s': {'rms': 4.0, 'rms_seeds': [4.0, 3.0]}},
             'indi': {'s': {'rms': 5.0, 'rms_seeds': [5.0, 1.0]}},
             'ladrc': {'s': {'rms': 9.0, 'rms_seeds': [9.0, 9.0]}}}
    base, r, lo, hi = bm.ratio({'table': table}, 's', 'dtdo_default')
    assert base == 'pid' and r == pytest.approx(4.0, rel=1e-12)
    assert (lo, hi) == pytest.approx((0.5, 4.0), rel=1e-12)  # draw 1: indi's 1.0 over 2.0


def test_monte_carlo_conditions_run_on_the_paper_model():
    cond = Conditions.nominal(2, fault_onset=np.inf)
    res = bm.evaluate('pid', {'kp_att': np.array([6.0, 8.0])}, cond)
    assert res.rms_pre.shape == (2, 3) and not res.diverged.any()


def test_the_readme_shows_the_benchmark_table_of_the_results(results):
    text = open(os.path.join(ROOT, 'README.md'), encoding='utf-8').read()
    assert '\n'.join(render.readme_table(results)) in text


def _fake_flight(vehicle, name, seed=1, budget=bm.BUDGET, draws=bm.DRAWS):
    gains = {'k': float(len(name) + len(vehicle))}
    return {'gains': gains}, {'train': {'rms': 1.0}}, {f'{vehicle}_case': {'rms': gains['k']}}


def _fake_tick(target, baseline, gains, seed=1, draws=bm.DRAWS):
    return ({'gains': dict(gains), 'tuned_for': bm.base_vehicle(target)}, {},
            {f'{target}_case': {'rms': gains['k']}})


def test_the_scheduler_flies_every_job_once_and_the_tick_baselines_on_their_tuned_gains(
        monkeypatch):
    # The flights are replaced by cheap ones (their figures are checked above against
    # results.json); what is under test is the job graph and the tables built from it.
    monkeypatch.setattr(bm, 'vehicles', lambda: ['px4_sih', 'px4_sih_stream'])
    monkeypatch.setattr(bm, 'fly_controller', _fake_flight)
    monkeypatch.setattr(bm, 'fly_tick_tuned', _fake_tick)
    out = bm.run(budget=(2, 1), draws=1, workers=1)
    for v in ('px4_sih', 'px4_sih_stream'):
        ticks = [b + bm.TICK for b in bm.BASELINES] if v.endswith(bm.STREAM) else []
        assert list(out['tuned'][v]) == [*bm.flown(v), *ticks]
    for b in bm.BASELINES:  # flown on the stream with the gains tuned on the tick
        tick = out['tuned']['px4_sih_stream'][b + bm.TICK]
        assert tick == {'gains': out['tuned']['px4_sih'][b]['gains'], 'tuned_for': 'px4_sih'}
        assert out['table'][b + bm.TICK] == {'px4_sih_stream_case': {'rms': tick['gains']['k']}}
    jobs = out['seconds']['jobs']
    assert len(jobs) == len({(v, n) for v, n, _ in jobs}) == 2 * len(bm.flown('px4_sih')) + 3
    assert 'pid_px4' in bm.flown('px4_sih') and 'pid_crazyflie' not in bm.flown('px4_sih')
