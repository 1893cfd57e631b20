"""docs/timing.md is generated from the code: re-render and re-simulate checks, the case matrix."""

import json
import os

import pytest

from dtdo_attitude.bench import timing as tm

pytestmark = pytest.mark.slow  # whole flights and tuning runs: make test, not test-fast

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope='module')
def results():
    with open(os.path.join(ROOT, 'benchmarks', 'timing.json'), encoding='utf-8') as fh:
        return json.load(fh)


def test_timing_md_is_exactly_the_rendering_of_the_results(results):
    text = open(os.path.join(ROOT, 'docs', 'timing.md'), encoding='utf-8').read()
    assert text == tm.render(results)


def test_the_readme_table_is_the_rendering_of_the_results(results):
    readme = open(os.path.join(ROOT, 'README.md'), encoding='utf-8').read()
    assert tm.readme_table(results) in readme
    assert tm.summary_line(results) in readme
    assert tm.lag_line(results) in readme


def test_every_airframe_rate_and_condition_was_flown(results):
    assert set(results['table']) == {tm.key(*c) for c in tm.cases()}
    assert len(tm.cases()) == 3 * 4 * 4 + 3 * 2 * 2
    for row in results['table'].values():
        assert len(row['rms']) == len(row['peak']) == 3


# Two goals met, one with room and one closer (bursts of 5 at 100 Hz on the crazyflie,
# 5.3e-4 against 1e-3). Not the 50 Hz bursts:
# their transients reach 0.2 rad, where a flight's figures move with the processor and its
# floating point (when the crazyflie tumbled there, they re-flew 2-20% off on an AMD EPYC).
@pytest.mark.parametrize('case', [('px4_sih', 100.0, 'jitter', 1.0),
                                  ('crazyflie', 100.0, 'bursts', 1.0)])
def test_a_recorded_figure_is_what_the_code_computes(results, case):
    row = tm.flight(*case, seed=results['seed'])
    recorded = results['table'][tm.key(*case)]
    assert row['diverged'] == recorded['diverged']
    assert row['rms'] == pytest.approx(recorded['rms'], rel=1e-6)
    assert row['peak'] == pytest.approx(recorded['peak'], rel=1e-6)


@pytest.mark.parametrize('airframe', tm.AIRFRAMES)
def test_the_bench_flies_the_controller_the_node_ships_with_the_airframe_file(airframe):
    # `ros2 run dtdo_attitude controller --params-file config/airframes/<airframe>.yaml`:
    # the node's defaults (its 3 ms model.input_delay), the file, and gains: auto. The bench
    # flew the paper's 0 ms model once, and with it a 2 Hz Q-filter on the crazyflie, not 4.
    from dtdo_attitude.params import scenario as sc
    from dtdo_attitude.params.nodes import controller_defaults
    from dtdo_attitude.params.table import resolve

    values = controller_defaults()
    values.update(sc.load_airframe(airframe))
    node = sc.build_core(resolve(values))
    s = tm.scenario(airframe)
    assert s.model == node[0]
    assert s.gains == node[1]
    assert tm.TRANSPORT == pytest.approx(node[0].input_delay, abs=1e-12)
    if airframe == 'crazyflie':
        assert s.gains.observer_bandwidth == pytest.approx(4.0, abs=1e-12)


@pytest.mark.parametrize('condition, field, value', [
    ('jitter', 'jitter', 0.01), ('drops', 'drop', 0.05), ('bursts', 'burst', 5),
    ('clean', 'jitter', 0.0)])
def test_each_condition_is_the_stream_it_names(condition, field, value):
    spec = tm.timing(100.0, condition)
    assert spec.rate == 100.0 and getattr(spec, field) == pytest.approx(value, abs=1e-12)


def test_with_the_rotors_joint_authority_known_bursts_at_50_hz_no_longer_lose_the_crazyflie():
    # Five samples every 100 ms: the tick flies predictions alone in between. A command each
    # axis at its own limit at once is more than four rotors give; recorded as flown it
    # carried the vehicle off (measured: 1.6 rad RMS, peaks past 3 rad). Limited to what
    # the rotors deliver together (core/mixer.py) it holds: 4.7e-3 rad, peaks 0.26.
    import dataclasses

    from dtdo_attitude.bench.liveloop import fly

    s = tm.scenario('crazyflie')
    spec = tm.timing(50.0, 'bursts')
    held = fly(s, spec, tm.options(spec), seed=1)
    blind = dataclasses.replace(s, model=dataclasses.replace(s.model, rotors=None))
    lost = fly(blind, spec, tm.options(spec), seed=1)
    after = s.fault_time + tm.SETTLE
    assert not held.diverged and max(held.rms_after(after)) < 1e-2
    assert max(held.peak_after(s.fault_time)) < 0.5
    assert max(lost.rms_after(after)) > 0.3
