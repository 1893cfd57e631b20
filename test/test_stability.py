"""Tests of the sampled-data stability analysis (DESIGN.md §2 facts, property tests)."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from dtdo_attitude.params import scenario as sc
from dtdo_attitude.core.controller import DtdoGains
from dtdo_attitude.core.exceptions import ParameterError
from dtdo_attitude.core.model import QuadModel
from dtdo_attitude.sim.simulate import simulate
from dtdo_attitude.analysis.stability import analyze, closed_loop_matrix, delay_margin, noise_gain

M = QuadModel()
PAPER = DtdoGains()


def test_paper_gains_on_paper_plant_have_the_designed_poles():
    assert analyze(M, PAPER, 'euler').spectral_radius == pytest.approx(0.2, abs=1e-9)
    eig = np.sort(np.abs(np.linalg.eigvals(closed_loop_matrix(M, PAPER, 0, 'euler'))))
    assert eig[-2:] == pytest.approx([0.02, 0.2], abs=1e-9)


@pytest.mark.parametrize('observer,expected', [(True, 3.0), (False, 1.3)])
def test_paper_gains_are_unstable_on_the_sampled_continuous_plant(observer, expected):
    g = DtdoGains(use_observer=observer)
    assert analyze(M, g, 'zoh').spectral_radius == pytest.approx(expected, abs=0.02)


def test_zoh_discretization_restores_the_designed_poles_on_the_continuous_plant():
    g = DtdoGains(discretization='zoh')
    assert analyze(M, g, 'zoh').spectral_radius == pytest.approx(0.2, abs=1e-9)


def test_paper_gains_tolerate_about_a_tenth_of_a_period_of_delay():
    margin = delay_margin(M, DtdoGains(discretization='zoh'), 'zoh')
    assert 0.05 < margin < 0.12
    assert analyze(M, DtdoGains(discretization='zoh'), 'zoh', margin + 0.01).spectral_radius > 1


def test_default_ros_gains_have_at_least_30_percent_delay_margin():
    from dtdo_attitude.core import defaults as D
    from dtdo_attitude.core.controller import DtdoGains
    DEFAULT_GAINS = DtdoGains(a1=D.NODE_A1, zeta=D.NODE_ZETA, discretization='zoh')
    margin = delay_margin(M, DEFAULT_GAINS, 'zoh')
    assert margin >= 0.3
    assert analyze(M, DEFAULT_GAINS, 'zoh', 0.3).spectral_radius < 0.9


def test_no_positive_gains_stabilize_euler_law_on_continuous_plant():
    grid = np.linspace(0.0, 0.99, 12)
    best = min(analyze(M, DtdoGains(a1=(a,) * 3, zeta=(z,) * 3), 'zoh').spectral_radius
               for a in grid for z in grid)
    assert best > 1.0


def test_integer_and_fractional_delays_build_consistent_matrices():
    g = DtdoGains(a1=(-0.7,) * 3, zeta=(-0.7,) * 3, discretization='zoh')
    assert closed_loop_matrix(M, g, 0, 'zoh', 1.5).shape == (6, 6)
    r_below = analyze(M, g, 'zoh', 0.999).spectral_radius
    r_at = analyze(M, g, 'zoh', 1.0).spectral_radius
    assert r_below == pytest.approx(r_at, abs=1e-2)  # continuous in the delay


def test_noise_gain_grows_with_faster_gains_and_is_inf_when_unstable():
    slow = noise_gain(M, DtdoGains(a1=(-0.8,) * 3, zeta=(-0.8,) * 3, discretization='zoh'))
    fast = noise_gain(M, DtdoGains(discretization='zoh'))
    assert fast[0] > slow[0] > 0.0
    assert noise_gain(M, PAPER, 'zoh') == (math.inf, math.inf)


@pytest.mark.parametrize('kwargs,match', [({'plant_sampling': 'tustin'}, 'plant_sampling'),
                                          ({'delay_fraction': -0.1}, 'input_delay'),
                                          ({'plant_inertia_scale': 0.0}, 'plant_inertia_scale')])
def test_bad_analysis_arguments_are_named(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        closed_loop_matrix(M, PAPER, **kwargs)


gain = st.floats(-0.98, 0.98)


def _assert_a_long_hold_agrees(radius, overrides):
    """Hold zero for 20 s from 1 mrad off: it settles below 1e-6 iff the radius is < 1."""
    r = simulate(sc.load('paper', {
        'duration': 20.0, 'reference.type': 'hold', 'reference.amplitude': 0.0,
        'disturbance.enabled': False, 'fault.type': 'none',
        'initial.attitude': [1e-3, -1e-3, 1e-3], **overrides}))
    final = 0.0 if r.diverged else float(np.max(np.abs(r.tracking_error[-50:])))
    if radius < 1.0:
        assert not r.diverged and final < 1e-6, (radius, final)
    else:
        assert r.diverged or final > 1e-2, (radius, final)


@settings(max_examples=25, deadline=None)
@given(a=gain, z=gain, disc=st.sampled_from(['euler', 'zoh']),
       plant=st.sampled_from(['euler', 'continuous']), observer=st.booleans())
@pytest.mark.slow
def test_analysis_and_long_simulation_agree_on_stability(a, z, disc, plant, observer):
    g = DtdoGains(a1=(a,) * 3, zeta=(z,) * 3, discretization=disc, use_observer=observer)
    radius = analyze(M, g, 'euler' if plant == 'euler' else 'zoh').spectral_radius
    assume(abs(radius - 1.0) > 0.03)
    _assert_a_long_hold_agrees(radius, {'plant': plant, 'discretization': disc,
                                        'use_observer': observer, 'a1': a, 'zeta': z})


@settings(max_examples=15, deadline=None)
@given(a=st.floats(-0.95, 0.3), bw=st.floats(1.0, 30.0), order=st.sampled_from([1, 2]))
@pytest.mark.slow
def test_the_analysis_carries_either_q_filter_and_agrees_with_a_long_simulation(a, bw, order):
    g = DtdoGains(a1=(a,) * 3, zeta=(a,) * 3, discretization='zoh', observer_bandwidth=bw,
                  observer_order=order)
    radius = analyze(M, g, 'zoh', 0.6).spectral_radius  # with 0.6 T0 of delay: both sides
    assume(abs(radius - 1.0) > 0.03)
    _assert_a_long_hold_agrees(radius, {
        'plant': 'continuous', 'discretization': 'zoh', 'a1': a, 'zeta': a,
        'observer.bandwidth': bw, 'observer.order': order, 'input_delay': 0.6})


@settings(max_examples=15, deadline=None)
@given(a=st.floats(-0.95, 0.3), bw=st.floats(1.0, 30.0), k1=st.floats(0.05, 1.0),
       k2=st.floats(0.05, 1.0))
@pytest.mark.slow
def test_the_analysis_reads_the_estimator_blend_and_agrees_with_a_long_simulation(a, bw, k1, k2):
    g = DtdoGains(a1=(a,) * 3, zeta=(a,) * 3, discretization='zoh', observer_bandwidth=bw,
                  angle_gain=k1, rate_gain=k2)
    radius = analyze(M, g, 'zoh', 0.6).spectral_radius
    assume(abs(radius - 1.0) > 0.03)
    _assert_a_long_hold_agrees(radius, {
        'plant': 'continuous', 'discretization': 'zoh', 'a1': a, 'zeta': a,
        'observer.bandwidth': bw, 'estimator.angle_gain': k1, 'estimator.rate_gain': k2,
        'input_delay': 0.6})


def test_a_blend_moves_the_loop_poles_the_analysis_reports():
    """The blend is read off the controller, not assumed away: it changes the radius."""
    whole = DtdoGains(a1=(-0.3,) * 3, zeta=(-0.3,) * 3, discretization='zoh',
                      observer_bandwidth=8.0)
    radii = [analyze(M, dataclasses.replace(whole, angle_gain=k, rate_gain=k), 'zoh')
             .spectral_radius for k in (1.0, 0.5, 0.2)]
    assert radii[0] < radii[1] < radii[2] < 1.0, radii   # slower to learn, still stable
    assert radii[2] - radii[0] > 0.05, radii


def test_the_type_2_q_filter_adds_its_second_low_pass_to_the_loop_state():
    one = DtdoGains(discretization='zoh', observer_bandwidth=4.0)
    two = dataclasses.replace(one, observer_order=2)
    assert closed_loop_matrix(M, two).shape[0] == closed_loop_matrix(M, one).shape[0] + 2
