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


def test_misses_are_counted_by_the_draw_s_kind_and_axis():
    cond = mc.draw(400, 5)
    alive = mc.survivable(cond)
    yaw = np.where(cond.fault_type == mc.NONE, cond.step_torque[:, 2] != 0.0,
                   cond.fault_axes[:, 2])
    res = {'controller': 'x', 'rms_post': np.where(yaw, 1.0, 1e-4),
           'diverged': np.zeros(400, dtype=bool), 'conditions': cond, 'wall_s': 1.0,
           'integration_steps': 1}
    s = mc.summary(res)
    for kind, code in (('additive', mc.ADDITIVE), ('loss', mc.LOSS), ('step', mc.NONE)):
        on = alive & yaw & (cond.fault_type == code)
        assert s['misses'][f'{kind} yaw'] == on.sum() > 0  # exact: counts
        assert s['misses'][f'{kind} roll'] == 0 == s['misses'][f'{kind} pitch']
    # exact: counts; the stuck draws are counted apart, not as misses
    assert sum(s['misses'].values()) == (alive & yaw).sum() < yaw.sum()


def test_a_sample_a_period_old_lets_a_yaw_step_grow_about_twice_as_far_as_a_fresh_one():
    from dtdo_attitude.bench.benchmark import Case, evaluate, imu_stream

    c = mc.sensor_draw(1000, 0)[0].take(np.array([10]))  # a draw of the shipped Monte Carlo
    assert c.fault_type[0] == mc.NONE and c.step_torque[0, 2] > 7.0  # 25% of the authority
    c.noise_angle[:], c.noise_rate[:] = 0.0, 0.0
    gains = {k: np.full(1, v) for k, v in mc.DEFAULT_GAINS['dtdo_default'].items()}

    def peak(imu):
        res = evaluate('dtdo_default', gains, Case('d', '', c, duration=20.0, imu=imu),
                       history=True)
        t, e = np.asarray(res.history['t']), np.asarray(res.history['error'])[:, 0, 2]
        return np.abs(e[t >= c.fault_onset[0]]).max()

    clean = dict(rate=100.0, latency=0.0, jitter=0.0, drop=0.0)  # the tick's rate, a phase
    tick, fresh, old = (peak(None), peak(imu_stream(clean, 3, 0.0095)),
                        peak(imu_stream(clean, 3, 0.0001)))
    assert fresh == pytest.approx(tick, rel=0.1)  # 0.5 ms old: as on the tick (0.084 rad)
    assert 1.6 * fresh < old < 2.2 * fresh       # 9.9 ms old: 0.156 rad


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


def test_sensor_draws_keep_the_faults_and_take_the_bmi088_noise_of_their_stream():
    from dtdo_attitude.bench.benchmark import bmi088_noise

    plain = mc.draw(200, seed=4)
    cond, stream = mc.sensor_draw(200, seed=4)
    np.testing.assert_array_equal(cond.fault_type, plain.fault_type)
    np.testing.assert_array_equal(cond.fault_magnitude, plain.fault_magnitude)
    np.testing.assert_array_equal(cond.delay, plain.delay)
    assert set(stream.tolist()) == {0, 1}  # both streams drawn
    for k, timing in enumerate(mc.STREAMS.values()):
        angle, rate = bmi088_noise(timing['rate'])
        factor = cond.noise_rate[stream == k] / rate  # rel 1e-12: one product each
        assert np.all((factor >= 0.5) & (factor <= 2.0))
        np.testing.assert_allclose(cond.noise_angle[stream == k] / angle, factor, rtol=1e-12)


def test_sensor_runs_come_back_in_the_draws_order_whatever_their_batches():
    # The runs are batched by stream (one realization per SENSOR_BATCH draws): each figure
    # must come back to its own draw. Flown again alone in its batch's stream, a draw gives
    # the same RMS (the noise is keyed by run id, the stream by the batch).
    from dtdo_attitude.bench.benchmark import Case, evaluate

    res = mc.run('dtdo_default', 12, seed=2, duration=4.0, workers=1, sensors=True)
    cond, stream = mc.sensor_draw(12, seed=2)
    parts = list(mc._sensor_jobs(cond, stream, 2))
    assert sorted(np.concatenate([idx for idx, _ in parts]).tolist()) == list(range(12))
    gains = {k: np.full(1, v) for k, v in mc.DEFAULT_GAINS['dtdo_default'].items()}
    idx, imu = parts[-1]
    i = int(idx[-1])
    alone = evaluate('dtdo_default', {k: np.full(len(idx), v[0]) for k, v in gains.items()},
                     Case('draws', '', cond.take(idx), duration=4.0, imu=imu), seed=2)
    np.testing.assert_allclose(res['rms_post'][i], alone.rms_post.max(axis=1)[-1],
                               rtol=1e-9, equal_nan=True)
    assert res['streams'][i] == list(mc.STREAMS)[stream[i]]
    s = mc.summary(res)
    per_stream = sum(v['survivable_runs'] for v in s['by_stream'].values())
    assert s['sensors'] and per_stream == s['survivable_runs']  # exact: counts of runs


def test_the_monte_carlo_figures_are_rendered_from_their_results():
    import json
    import os

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, 'benchmarks', 'montecarlo.json'), encoding='utf-8') as fh:
        results = json.load(fh)
    with open(os.path.join(root, 'docs', 'montecarlo.md'), encoding='utf-8') as fh:
        assert fh.read() == mc.render(results)
    assert results['runs'] == 1000
    # On the tick and through the streams, and there the baselines' tick gains as well.
    assert [r['controller'] for r in results['rows']] == [*mc.NAMES, *mc.NAMES, *mc.TICKED]
    sweep = results['bandwidth_sweep']
    assert [r['observer_bandwidth'] for r in sweep] == list(mc.SWEEP_BANDWIDTHS)
    shipped = [r for r in results['rows'] if r['controller'] == 'dtdo_default' and r['sensors']]
    (row,) = [r for r in sweep if r['shipped']]
    # exact: the sweep's shipped row is the dtdo_default flight itself, and it is robust
    assert row['success_rate'] == shipped[0]['success_rate'] and row['robust']
    with open(os.path.join(root, 'README.md'), encoding='utf-8') as fh:
        assert '\n'.join(mc.readme_table(results)) in fh.read()


def test_the_sweep_s_radii_are_the_node_s_design_analysed_now():
    import json
    import os
    from dataclasses import replace

    from dtdo_attitude.analysis.design import evaluate
    from dtdo_attitude.bench.benchmark import paper_node_design

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, 'benchmarks', 'montecarlo.json'), encoding='utf-8') as fh:
        sweep = json.load(fh)['bandwidth_sweep']
    model, d = paper_node_design()
    for r in sweep:
        assert (r['a1'], r['zeta']) == (d.gains.a1[0], d.gains.zeta[0])  # exact: the design's
        assert r['shipped'] == (r['observer_bandwidth'] == d.gains.observer_bandwidth)
        g = replace(d.gains, observer_bandwidth=r['observer_bandwidth'])
        worst, _, _ = evaluate(model, g, d.box)
        # an eigenvalue on another BLAS: a relative 1e-6 (the corner named may tie)
        assert worst == pytest.approx(r['worst_radius'], rel=1e-6)
