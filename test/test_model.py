"""Tests of the attitude model (paper Table 1 and the Euler step)."""

import pytest

from dtdo_attitude.core.exceptions import ParameterError
from dtdo_attitude.core.model import QuadModel


def test_table1_defaults_give_paper_alpha_and_beta():
    m = QuadModel()
    assert m.alpha == pytest.approx((-1.0 / 3.0, 1.0 / 3.0, 0.0), abs=1e-15)
    assert m.beta == pytest.approx((0.2 / 0.03, 0.2 / 0.03, 25.0), rel=1e-15)
    assert m.sample_period == 0.01


def test_coupling_matches_paper_F():
    m = QuadModel(ixx=0.02, iyy=0.03, izz=0.05)
    p, q, r = 0.3, -0.7, 1.1
    f = m.coupling((p, q, r))
    a1, a2, a3 = m.alpha
    assert f == pytest.approx((a1 * q * r, a2 * p * r, a3 * p * q), rel=1e-15)


def test_euler_step_is_the_paper_difference_equation():
    m = QuadModel()
    x1, x2, u = (0.1, -0.2, 0.3), (0.5, 0.4, -0.3), (1.0, -2.0, 0.5)
    d1, d2 = (1e-3, 2e-3, 3e-3), (-1e-3, 0.0, 4e-3)
    n1, n2 = m.euler_step(x1, x2, u, d1, d2)
    f = m.coupling(x2)
    for j in range(3):
        assert n1[j] == pytest.approx(0.01 * x2[j] + x1[j] + d1[j], abs=1e-15)
        assert n2[j] == pytest.approx(0.01 * f[j] + x2[j] + 0.01 * m.beta[j] * u[j] + d2[j],
                                      abs=1e-15)


def test_derivative_is_the_continuous_model():
    m = QuadModel()
    dx1, dx2 = m.derivative((0, 0, 0), (0.1, 0.2, 0.3), (1.0, 1.0, 1.0), d2=(0.5, 0, 0))
    assert dx1 == (0.1, 0.2, 0.3)
    assert dx2[0] == pytest.approx(m.alpha[0] * 0.2 * 0.3 + m.beta[0] + 0.5)


def test_torque_round_trip():
    m = QuadModel()
    u = (1.5, -2.0, 0.25)
    assert m.command_from_torque(m.torque(u)) == pytest.approx(u)
    assert m.torque(u) == pytest.approx((0.3, -0.4, 0.25))


@pytest.mark.parametrize('field,value,match', [
    ('sample_period', 0.0, r'sample_period: expected a value in \[0.0001, 1\], got 0.0'),
    ('sample_period', -0.01, 'sample_period'),
    ('ixx', 0.0, r'model.ixx: expected a value in \[1e-06, 100\], got 0.0'),
    ('izz', -1.0, 'model.izz'),
    ('arm_length', float('nan'), 'model.arm_length'),
    ('iyy', float('inf'), 'model.iyy'),
])
def test_non_positive_constants_are_rejected_by_name(field, value, match):
    with pytest.raises(ParameterError, match=match):
        QuadModel(**{field: value})


def test_scaled_model_multiplies_inertia():
    m = QuadModel().scaled(1.2)
    assert m.ixx == pytest.approx(0.036)
    assert m.beta[0] == pytest.approx(0.2 / 0.036)
