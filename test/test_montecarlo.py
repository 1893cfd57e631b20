"""Monte Carlo engine: seeded draws, local pool and a Dask LocalCluster give identical results."""

import numpy as np

from dtdo_attitude.bench import montecarlo as mc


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
