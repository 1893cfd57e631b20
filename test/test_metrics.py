"""Tests of the metrics helpers: the true tracking error against a reference on its own stamps."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dtdo_attitude.analysis.metrics import truth_error


@settings(max_examples=50, deadline=None)
@given(st.floats(-2.0, 2.0), st.floats(-1.0, 1.0), st.floats(0.0, 0.009))
def test_a_linear_reference_is_interpolated_exactly_at_the_truth_stamps(slope, offset, phase):
    t_ref = np.arange(0.0, 1.0, 0.01)
    ref = np.column_stack([slope * t_ref + offset] * 3)
    t_truth = np.arange(0.0, 1.0, 0.001) + phase
    attitude = np.column_stack([slope * t_truth + offset + 1e-3] * 3)
    t, e = truth_error(t_truth, attitude, t_ref, ref)
    assert t[0] >= t_ref[0] and t[-1] <= t_ref[-1] and len(t) > 900
    assert e == pytest.approx(np.full_like(e, 1e-3), abs=1e-9)


def test_a_whole_turn_is_no_error_and_the_error_is_wrapped():
    t = np.array([0.0, 1.0, 2.0])
    ref = np.zeros((3, 3))
    attitude = np.array([[2 * np.pi, 0.0, 0.1], [0.0, -2 * np.pi + 0.2, 0.0],
                         [np.pi + 0.1, 0.0, 0.0]])
    _, e = truth_error(t, attitude, t, ref)
    assert e[0] == pytest.approx([0.0, 0.0, 0.1], abs=1e-12)
    assert e[1] == pytest.approx([0.0, 0.2, 0.0], abs=1e-12)
    assert e[2][0] == pytest.approx(-np.pi + 0.1, abs=1e-12)


def test_without_two_references_there_is_no_error_to_take():
    t, e = truth_error([0.0, 1.0], np.zeros((2, 3)), [0.5], np.zeros((1, 3)))
    assert t.shape == (0,) and e.shape == (0, 3)
