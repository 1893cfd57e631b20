"""The gains: auto design: robust over its box, from physics, for either Q-filter."""

import pytest

from dtdo_attitude.analysis import design as dz
from dtdo_attitude.analysis.stability import analyze, fault_response
from dtdo_attitude.params.nodes import controller_defaults
from dtdo_attitude.params.scenario import build_core, design_of, load_airframe, model_of

AIRFRAMES = ['paper', 'crazyflie', 'hummingbird', 'px4_sih']


def _node(airframe, **changes):
    """Return the values and the model of a controller node started with an airframe file."""
    values = {**controller_defaults(), **load_airframe(airframe), 'gains': 'auto', **changes}
    return values, model_of(values)


@pytest.mark.parametrize('airframe', AIRFRAMES)
def test_every_shipped_airframe_gets_a_design_robust_over_the_whole_box(airframe):
    values, model = _node(airframe)
    d = design_of(values)
    assert d.robust and d.worst_radius <= dz.LIMIT
    assert build_core(values)[1] == d.gains  # the node flies the design
    # the analysis re-run over the box gives the reported worst corner and nominal radius
    worst, where, nominal = dz.evaluate(model, d.gains, d.box)
    assert worst == pytest.approx(d.worst_radius, rel=1e-9) and where == d.worst_case
    assert analyze(model, d.gains).spectral_radius == pytest.approx(nominal, rel=1e-9)
    assert 'spectral radius' in d.summary() and d.box.lag_ratio == (0.5, 2.0)


@pytest.mark.parametrize('airframe', AIRFRAMES)
def test_the_design_searches_the_q_filter_the_user_chose(airframe):
    values, model = _node(airframe)
    one, two = design_of(values), design_of({**values, 'observer.order': 2})
    assert (one.gains.observer_order, two.gains.observer_order) == (1, 2)
    assert two.robust and two.gains.observer_bandwidth > 0.0
    if airframe == 'paper':  # instant actuators: the type-2 design rejects a fault step
        # better (measured 3.38e-3 against 3.65e-3 rad s^0.5 per unit; px4_sih 1.02e-2
        # against 1.37e-2, the crazyflie and the hummingbird worse: 1.6e1 against 1.3e1,
        # 2.9e-2 against 2.6e-2)
        assert fault_response(model, two.gains) < fault_response(model, one.gains)


@pytest.mark.parametrize('airframe', AIRFRAMES)
def test_the_design_flies_the_estimator_blend_the_user_chose_behind_a_q_filter(airframe):
    values, model = _node(airframe, **{'estimator.angle_gain': 0.5,
                                       'estimator.rate_gain': 0.5})
    d = design_of(values)
    assert (d.gains.angle_gain, d.gains.rate_gain) == (0.5, 0.5)
    assert d.gains.observer_bandwidth > 0.0   # the blend predicts with the filtered estimate
    assert d.robust and d.worst_radius <= dz.LIMIT
    assert build_core(values)[1] == d.gains


@pytest.mark.parametrize('period,imu_rate,age', [(0.01, 100.0, 1.0), (0.01, 1000.0, 0.1),
                                                 (0.004, 100.0, 2.5), (0.01, 20.0, 5.0)])
def test_the_design_covers_samples_as_old_as_the_imu_period_says(period, imu_rate, age):
    # A 250 Hz tick on PX4's 100 Hz odometry flies samples up to 2.5 ticks old: the design's
    # box says so (it was cut at one tick, and the design then took no account of it).
    # Samples 2.5 and 5 ticks old leave no design below LIMIT (0.975): the most robust is
    # taken, 0.976 in both (below 0.98, the LIMIT before 2026-12-24).
    values, model = _node('px4_sih', sample_period=period, **{'design.imu_rate': imu_rate})
    d = design_of(values)
    assert d.box.age == pytest.approx((0.0, age), rel=1e-12)
    bound = dz.LIMIT if age <= 1.0 else 0.98
    assert d.robust and d.worst_radius <= bound
    worst, _, _ = dz.evaluate(model, d.gains, d.box)   # over the whole age range
    assert worst <= bound
