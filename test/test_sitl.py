"""The PX4 SITL runs on record (bench/sitl.py): what is kept, BENCHMARKS.md's section, README."""

import os

import pytest
from dtdo_attitude.bench import sitl

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHIPPED = ['--params-file', '/x/config/airframes/px4_sih.yaml',
           '--params-file', '/x/config/px4/offboard.yaml',
           '--params-file', '/x/config/px4/sih.yaml']


def _flight(rms, truth=None, est=None):
    f = {'flown': True, 'post_fault_rms': rms, 'post_fault_peak': [3 * v for v in rms],
         'wave_rms_before_fault': rms, 'odometry_gap_ms': {'p95': 12.5, 'max': 16.0},
         'exit_codes': [0, 0], 'error_each_second': [[0.0] * 4] * 27, 'answers': {}}
    f['truth'] = {'available': False, 'reason': 'no log'} if truth is None else {
        'available': True, 'post_fault_rms': truth, 'post_fault_peak': truth,
        'wave_rms_before_fault': truth, 'samples': 2500, 'log': 'a.ulg', 'clock_check_rad': 0.0}
    if est is not None:
        f['estimate_error'] = {'post_fault_rms': est, 'post_fault_mean': est,
                               'before_fault_rms': est, 'before_fault_mean': est}
    return f


def _result(args=SHIPPED, native=True):
    out = {'fault': 'CA_ROTOR0_CT 13.0 at 15 s', 'controller_args': list(args),
           'dtdo': _flight([0.01, 0.02, 0.03], [0.02, 0.04, 0.06], [0.01, 0.02, 0.03])}
    if native:
        out['px4'] = _flight([0.05, 0.04, 0.09], [0.06, 0.04, 0.12], [0.01, 0.0, 0.03])
    return out


def test_a_run_keeps_its_figures_without_the_per_second_trace(tmp_path):
    runs = sitl.record(str(tmp_path), _result(), '2026-12-24', 'a CPU, 2 cores', 'abc1234')
    assert len(runs) == 1 and sitl.on_record(str(tmp_path)) == runs
    run = runs[0]
    assert run['shipped'] and run['machine'] == 'a CPU, 2 cores' and run['commit'] == 'abc1234'
    assert run['dtdo']['truth']['post_fault_rms'] == [0.02, 0.04, 0.06]
    assert run['px4']['estimate_error']['post_fault_mean'] == [0.01, 0.0, 0.03]
    assert 'error_each_second' not in run['dtdo'] and run['dtdo']['odometry_gap_p95_ms'] == 12.5


@pytest.mark.parametrize('args, expected', [
    (SHIPPED, True),
    ([a.replace('/x/', '') for a in SHIPPED], True),              # relative, as typed
    (SHIPPED[:4], False),                                         # before config/px4/sih.yaml
    (SHIPPED[2:4] + SHIPPED[:2] + SHIPPED[4:], False),            # another order
    (SHIPPED + ['--params-file', '/x/tuned.yaml'], False),        # a fourth file
    (SHIPPED + ['-p', 'model.ixx:=0.025'], False),                # one more parameter
    (['--params-file', '/x/tuned.yaml'], False),
])
def test_a_run_is_the_shipped_configuration_only_with_its_files_in_order(args, expected):
    assert sitl.shipped(args) is expected


def test_only_the_shipped_configuration_with_both_pilots_and_the_truth_is_compared(tmp_path):
    root = str(tmp_path)
    sitl.record(root, _result(), 'd1')
    sitl.record(root, _result(SHIPPED + ['-p', 'estimator.rate_gain:=0.5']), 'd2')
    sitl.record(root, _result(native=False), 'd3')
    no_truth = _result()
    no_truth['px4']['truth'] = {'available': False, 'reason': 'no log'}
    sitl.record(root, no_truth, 'd4')
    runs = sitl.on_record(root)
    assert [r['shipped'] for r in runs] == [True, False, True, True]
    text = '\n'.join(sitl.render(runs))
    assert '| d1, ? |' in text and not any(f'| {d}, ? |' in text for d in ('d2', 'd3', 'd4'))
    assert 'Other runs on record (3)' in text
    # the ratio is PX4's RMS over ours, per axis, on the truth
    assert '| 3.0 / 1.0 / 2.0 |' in text
    assert 'ours is 1.0-3.0x tighter than PX4\'s own against the truth and 2.0-5.0x on the ' \
        'odometry' in text
    assert sitl.readme_table(runs)[2] == '| ours | 0.010-0.010 / 0.020-0.020 / 0.030-0.030 | ' \
        '0.020-0.020 / 0.040-0.040 / 0.060-0.060 |'


def test_without_runs_the_section_says_so_and_the_readme_has_no_table(tmp_path):
    assert sitl.on_record(str(tmp_path)) == []
    assert 'No run on record.' in sitl.render([])
    assert sitl.readme_table([]) == []


def test_benchmarks_md_and_the_readme_show_the_runs_on_record():
    # BENCHMARKS.md as a whole is re-rendered with them by test_benchmark.py
    runs = sitl.on_record(ROOT)
    assert sitl.readme_table(runs), 'benchmarks/px4_sitl.json: no compared run on record'
    with open(os.path.join(ROOT, 'BENCHMARKS.md'), encoding='utf-8') as fh:
        assert '\n'.join(sitl.render(runs)) in fh.read()
    with open(os.path.join(ROOT, 'README.md'), encoding='utf-8') as fh:
        assert '\n'.join(sitl.readme_table(runs)) in fh.read()


@pytest.mark.parametrize('key', ['post_fault_rms', 'post_fault_peak', 'wave_rms_before_fault'])
def test_every_run_on_record_has_three_axes_of_finite_figures(key):
    for run in sitl.on_record(ROOT):
        if run['dtdo']['flown']:
            assert len(run['dtdo'][key]) == 3 and all(0.0 <= v < 10.0 for v in run['dtdo'][key])


def test_a_saved_run_re_renders_benchmarks_md_with_it(tmp_path):
    import shutil

    from dtdo_attitude.bench.benchmark import rerender

    (tmp_path / 'benchmarks').mkdir()
    shutil.copy(os.path.join(ROOT, 'benchmarks', 'results.json'), tmp_path / 'benchmarks')
    sitl.record(str(tmp_path), _result(), '2031-01-02')
    rerender(str(tmp_path))
    text = (tmp_path / 'BENCHMARKS.md').read_text(encoding='utf-8')
    assert '| 2031-01-02, ? | 0.010 / 0.020 / 0.030 | 0.020 / 0.040 / 0.060 |' in text
    assert text.index('## PX4 SITL') < text.index('## Plots')


def test_the_commit_flown_is_the_checkout_s():
    assert len(sitl.commit(ROOT)) >= 7
    assert sitl.commit('/') == ''


def test_a_flight_with_a_changed_tracked_file_is_recorded_dirty(tmp_path):
    import subprocess

    def git(*args):
        subprocess.run(['git', '-C', str(tmp_path), '-c', 'user.name=t', '-c',
                        'user.email=t@example.com', *args], check=True, capture_output=True)

    git('init', '-q')
    (tmp_path / 'config').mkdir()
    (tmp_path / 'config' / 'offboard.yaml').write_text('a: 1\n', encoding='utf-8')
    (tmp_path / 'README.md').write_text('# x\n', encoding='utf-8')
    git('add', 'config/offboard.yaml', 'README.md')
    git('commit', '-q', '-m', 'config')
    clean = sitl.commit(str(tmp_path))
    assert len(clean) >= 7 and not clean.endswith('-dirty')
    (tmp_path / 'config' / 'scratch.yaml').write_text('untracked: not flown\n', encoding='utf-8')
    (tmp_path / 'README.md').write_text('# a document, and the records --save writes\n',
                                        encoding='utf-8')
    assert sitl.commit(str(tmp_path)) == clean
    (tmp_path / 'config' / 'offboard.yaml').write_text('a: 2\n', encoding='utf-8')
    assert sitl.commit(str(tmp_path)) == clean + '-dirty'


def test_a_run_on_a_sih_with_its_noise_scaled_is_kept_but_never_compared(tmp_path):
    root = str(tmp_path)
    scaled = dict(_result(), sih_noise_scale={'gyro': 0.0, 'accel': 1.0})
    runs = sitl.record(root, scaled, 'd1')
    assert not runs[0]['shipped'] and runs[0]['sih_noise_scale'] == {'gyro': 0.0, 'accel': 1.0}
    unscaled = dict(_result(), sih_noise_scale={'gyro': 1.0, 'accel': 1.0})  # as SIH ships
    runs = sitl.record(root, unscaled, 'd2')
    assert [r['date'] for r in sitl._compared(runs)] == ['d2']


def test_the_estimate_s_change_within_the_loop_is_kept_and_shown_beside_the_goal(tmp_path):
    root = str(tmp_path)
    sitl.record(root, _result(), 'd1')                        # a run from before the figure
    with_floor = _result()
    with_floor['dtdo']['estimate_error']['post_fault_change_rms'] = [0.0021, 0.0018, 0.0015]
    runs = sitl.record(root, with_floor, 'd2')
    kept = runs[1]['dtdo']['estimate_error']['post_fault_change_rms']
    assert kept == [0.0021, 0.0018, 0.0015]
    text = '\n'.join(sitl.render(runs))
    assert 'within the 40 ms a command takes to act' in text
    assert '0.0021-0.0021 / 0.0018-0.0018 / 0.0015-0.0015 in our flights (1 of the runs)' in text
    assert 'within the 40 ms' not in '\n'.join(sitl.render(runs[:1]))
