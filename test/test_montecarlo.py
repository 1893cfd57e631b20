"""Monte Carlo engine: seeded draws, local pool and a Dask LocalCluster give identical results."""

import numpy as np
import pytest

from dtdo_attitude.bench import montecarlo as mc

pytestmark = pytest.mark.slow  # whole flights and tuning runs: make test, not test-fast


def test_draws_are_seeded_and_cover_the_fault_types():
    a, b, c = mc.draw(400, 5), mc.draw(400, 5), mc.draw(400, 6)
    assert np.array_equal(a.fault_onset, b.fault_onset)
    assert not np.array_equal(a.fault_onset, c.fault_onset)
    assert set(np.unique(a.fault_type)) == {0, 1, 2, 3}
    assert np.all((a.delay >= 0) & (a.delay <= 0.3))
    assert np.all((a.inertia_scale >= 0.8) & (a.inertia_scale <= 1.2))


def test_batching_does_not_change_results():
    one = mc.run('dtdo', 12, seed=2, duration=8.0, batch_size=12, workers=1)
    two = mc.run('dtdo', 12, seed=2, duration=8.0, batch_size=5, workers=2)
    assert np.isfinite(one['rms_post']).sum() >= 3  # some onsets fall inside 8 s
    assert np.array_equal(one['rms_post'], two['rms_post'], equal_nan=True)


def test_dask_local_cluster_on_loopback_gives_identical_results():
    from distributed import Client, LocalCluster

    local = mc.run('pid', 16, seed=4, duration=8.0, batch_size=8, workers=2)
    with LocalCluster(n_workers=2, threads_per_worker=1, host='127.0.0.1',
                      dashboard_address=None, processes=True) as cluster, \
            Client(cluster) as client:
        remote = mc.run('pid', 16, seed=4, duration=8.0, batch_size=8, scheduler=client)
        assert client.scheduler_info()['address'].startswith('tcp://127.0.0.1')
    assert np.isfinite(local['rms_post']).any()
    assert np.array_equal(local['rms_post'], remote['rms_post'], equal_nan=True)
    assert np.array_equal(local['diverged'], remote['diverged'])


def test_summary_reports_success_and_percentiles():
    s = mc.summary(mc.run('dtdo', 20, seed=1, duration=12.0, workers=1))
    assert s['runs'] == 20 and 0.0 <= s['success_rate'] <= 1.0
    assert s['rms_post_worst_axis']['p50'] is not None


def test_tune_rejects_unstable_candidates_and_returns_gains():
    best, score = mc.tune('dtdo', runs=4, budget=6, seed=0, duration=12.0)
    assert best is not None and -1 < best['a1'] < 1 and np.isfinite(score)


@pytest.mark.parametrize('wins,trials', [(0, 10), (3, 10), (10, 10), (957, 1000), (1, 1)])
def test_wilson_interval_matches_scipy(wins, trials):
    from scipy.stats import binomtest

    ci = binomtest(wins, trials).proportion_ci(confidence_level=0.95, method='wilson')
    low, high = mc.wilson(wins, trials)
    assert low == pytest.approx(ci.low, abs=1e-9) and high == pytest.approx(ci.high, abs=1e-9)


def test_draws_without_authority_are_counted_apart_from_the_success_rate():
    cond = mc.draw(400, 5)
    alive = mc.survivable(cond)
    assert np.array_equal(~alive, cond.fault_type == mc.STUCK)  # stuck axis: no authority
    res = {'controller': 'x', 'rms_post': np.where(alive, 1e-4, np.inf), 'diverged': ~alive,
           'conditions': cond, 'wall_s': 1.0, 'integration_steps': 1}
    s = mc.summary(res)
    assert s['success_rate'] == 1.0 and s['survivable_runs'] == alive.sum()  # exact: counts
    assert s['unsurvivable_runs'] == (~alive).sum() > 0  # exact: counts
    assert s['unsurvivable_bounded'] == 0
    assert s['success_rate_all_draws'] == pytest.approx(alive.mean())
    assert s['no_event_in_window'] == 0
    # exact: the same function on the same counts
    assert s['success_interval_95'] == list(mc.wilson(int(alive.sum()), int(alive.sum())))
    assert 0.98 < s['success_interval_95'][0] < 1.0 == s['success_interval_95'][1]


def test_draws_whose_fault_falls_after_the_run_are_left_out():
    cond = mc.draw(40, 5)
    late = cond.fault_onset > 8.0
    res = {'controller': 'x', 'rms_post': np.where(late, np.nan, 1e-4),
           'diverged': np.zeros(40, dtype=bool), 'conditions': cond, 'wall_s': 1.0,
           'integration_steps': 1}
    s = mc.summary(res)
    assert s['no_event_in_window'] == late.sum() > 0  # exact: counts
    assert s['survivable_runs'] + s['unsurvivable_runs'] == (~late).sum()  # exact: counts
    assert s['success_rate'] == 1.0


def test_airframe_draws_scale_to_its_authority_and_fly_the_rigid_body():
    from dtdo_attitude.bench.benchmark import _scenario

    limit = np.asarray(_scenario('crazyflie').gains.command_limit)
    paper, cf = mc.draw(50, 3), mc.draw(50, 3, limit)
    add = paper.fault_type == mc.ADDITIVE
    assert np.allclose(cf.fault_magnitude[add], paper.fault_magnitude[add] * limit / 30.0)
    out = mc.run('dtdo_default', 4, seed=3, duration=6.0, workers=1, airframe='crazyflie')
    assert out['airframe'] == 'crazyflie' and not out['diverged'].all()
