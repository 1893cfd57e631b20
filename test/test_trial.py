"""A gain trial: new gains flown for a window, kept if they hold, else the old ones back."""

import pytest

from dtdo_attitude.core.exceptions import ParameterError
from dtdo_attitude.core.trial import GainTrial

MS = 1_000_000


def test_a_trial_that_holds_its_bound_for_the_window_is_kept():
    trial = GainTrial(0.5, 0.1, ('model', 'gains'), 'tuned.yaml')
    for k in range(50):  # 10 ms ticks: 0 .. 0.49 s, still testing
        assert not trial.judge(k * 10 * MS, (0.05, -0.09, 0.0))
        assert trial.state == 'testing'
    assert not trial.judge(500 * MS, (0.0, 0.0, 0.0))
    assert trial.state == 'kept' and 'held 0.5 s' in trial.reason
    assert trial.worst == pytest.approx(0.09, abs=1e-12)
    assert not trial.judge(510 * MS, (9.0, 9.0, 9.0)) and trial.state == 'kept'  # ended


@pytest.mark.parametrize('error,recovering,reason', [
    ((0.0, -0.1001, 0.0), False, 'tracking error 0.1001 rad > tune.revert_error 0.1'),
    ((0.0, 0.0, 0.0), True, 'recovery engaged'),
])
def test_the_first_tick_past_the_bound_or_in_recovery_reverts(error, recovering, reason):
    trial = GainTrial(5.0, 0.1, ('model', 'gains'))
    assert not trial.judge(1_000 * MS, (0.0, 0.0, 0.0))
    assert trial.judge(1_250 * MS, error, recovering)
    assert trial.state == 'reverted'
    assert trial.reason == f'{reason} after 0.25 s'
    assert not trial.judge(1_260 * MS, error, recovering)  # reverted once


@pytest.mark.parametrize('window,bound,match', [
    (0.0, 0.1, r'tune.test_window: expected seconds > 0, got 0.0'),
    (1.0, -0.1, r'tune.revert_error: expected rad > 0, got -0.1'),
    (float('nan'), 0.1, r'tune.test_window: expected seconds > 0, got nan'),
])
def test_a_window_or_bound_that_is_not_positive_is_refused_with_the_value(window, bound, match):
    with pytest.raises(ParameterError, match=match):
        GainTrial(window, bound, ())
