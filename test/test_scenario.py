"""Tests of scenario files, the parameter table and overrides."""

import pytest

from dtdo_attitude.params import scenario as sc
from dtdo_attitude.core.exceptions import ParameterError, ParameterTypeError, ScenarioError
from dtdo_attitude.params.table import ALL_PARAMETERS, parse_overrides


def test_paper_scenario_is_table_4():
    s = sc.load('paper')
    assert s.gains.a1 == (0.02,) * 3 and s.gains.zeta == (0.2,) * 3
    assert (s.gains.rho, s.gains.rho2) == (0.1, 0.1)
    assert s.fault.magnitude == (5.0,) * 3 and s.fault_time == 10.0
    from dtdo_attitude.sim import build
    angles = build.reference(s.reference).sample(1.0)[0]
    assert angles[1] == pytest.approx(2.0 * 0.328626759, rel=1e-6)
    assert s.plant == 'euler' and s.duration == 30.0


def test_overrides_parse_yaml_values():
    ov = parse_overrides(['a1=[0.1, 0.2, 0.3]', 'use_observer=false', 'fault.type=stuck'])
    s = sc.load('paper', ov)
    assert s.gains.a1 == (0.1, 0.2, 0.3) and not s.gains.use_observer
    assert s.fault.type == 'stuck'


@pytest.mark.parametrize('ov,error,match', [
    ({'a_1': 0.1}, ScenarioError, "unknown parameter 'a_1'"),
    ({'zeta': 1.0}, ParameterError, r'zeta: expected 3 values in \(-1, 1\), got '
                                    r'\[1.0, 1.0, 1.0\]'),
    ({'sample_period': 0.0}, ParameterError, r'sample_period: expected a value in \[0.0001'),
    ({'model.ixx': -0.03}, ParameterError, 'model.ixx'),
    ({'plant': 'gazebo'}, ParameterError, 'plant: expected one of euler, continuous'),
    ({'duration': 'long'}, ParameterTypeError, "duration: expected a float, got 'long'"),
    ({'use_observer': 'maybe'}, ParameterTypeError, 'use_observer: expected a bool'),
    ({'a1': [0.1, 0.2]}, ParameterTypeError, 'a1: expected 3 values, got 2'),
    ({'duration': float('nan')}, ParameterError, 'duration: expected a finite number'),
    ({'plant': 'euler', 'input_delay': 0.3}, ScenarioError, 'input_delay: the euler plant'),
    ({'fault.type': 'loss_of_effectiveness'}, ScenarioError, 'fractions in'),
])
def test_bad_scenario_values_fail_with_one_clear_message(ov, error, match):
    with pytest.raises(error, match=match):
        sc.load('paper', ov)


def test_unknown_scenario_file_lists_the_shipped_ones():
    with pytest.raises(ScenarioError, match='shipped: .*paper'):
        sc.load('no-such-scenario')


def test_scenario_file_with_unknown_key_is_rejected(tmp_path):
    p = tmp_path / 'bad.yaml'
    p.write_text('fault: {type: additive, onset: 3}\n')
    with pytest.raises(ScenarioError, match="unknown parameter 'fault.onset'"):
        sc.load(str(p))


def test_errors_are_value_errors_for_callers():
    assert issubclass(ScenarioError, ValueError) and issubclass(ParameterError, ValueError)


def test_every_parameter_has_a_description_and_a_valid_default():
    for spec in ALL_PARAMETERS.values():
        assert spec.description
        assert spec.coerce(spec.default) == spec.default
