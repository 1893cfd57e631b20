"""Tests of the counter-based sensor noise."""

import numpy as np
import pytest

from dtdo_attitude.core.exceptions import ParameterError, ParameterTypeError
from dtdo_attitude.sim.noise import SensorNoise, gaussian


def test_noise_depends_only_on_seed_run_and_sample():
    a = SensorNoise(1e-3, 1e-2, seed=3, run_ids=[0, 1, 2])
    b = SensorNoise(1e-3, 1e-2, seed=3, run_ids=[2])
    assert np.array_equal(a.sample(7)[0][2], b.sample(7)[0][0])
    assert not np.array_equal(a.sample(7)[0][1], a.sample(7)[0][2])
    assert not np.array_equal(a.sample(7)[0], a.sample(8)[0])
    assert not np.array_equal(a.sample(7)[0], SensorNoise(1e-3, 1e-2, seed=4,
                                                          run_ids=[0, 1, 2]).sample(7)[0])
    za, zr = SensorNoise().sample(0)
    assert not za.any() and not zr.any()


def test_counter_normals_have_unit_moments():
    g = gaussian(np.arange(2000, dtype=np.int64), 5, 6)
    assert g.mean() == pytest.approx(0.0, abs=0.02)
    assert g.std() == pytest.approx(1.0, abs=0.02)


def test_standard_deviations_scale_each_channel():
    n = SensorNoise([1e-3, 0.0], [0.0, 1e-2], seed=1)
    a, r = n.sample(0)
    assert np.all(a[1] == 0) and np.all(r[0] == 0) and np.all(a[0] != 0)


def test_negative_std_is_named():
    with pytest.raises(ParameterError, match='noise.angle_std'):
        SensorNoise(angle_std=-1.0)


def test_rate_axes_scale_each_body_axis_of_the_rate_noise_alone():
    plain = SensorNoise(1e-3, 0.1, seed=2)
    sih = SensorNoise(1e-3, 0.1, seed=2, rate_axes=(1.4, 0.7, 0.3))
    (pa, pr), (sa, sr) = plain.sample(5), sih.sample(5)
    assert np.array_equal(pa, sa)                     # the attitude's noise is untouched
    np.testing.assert_allclose(sr, pr * [1.4, 0.7, 0.3], rtol=1e-15)
    r = np.array([sih.sample(k)[1][0] for k in range(4000)])
    np.testing.assert_allclose(r.std(axis=0), [0.14, 0.07, 0.03], rtol=0.05)


@pytest.mark.parametrize('axes', [(1.0, 1.0), (1.0, -0.5, 1.0), (1.0, float('nan'), 1.0)])
def test_rate_axes_that_are_not_three_non_negative_values_are_named(axes):
    with pytest.raises((ParameterError, ParameterTypeError), match='rate_axes: expected 3'):
        SensorNoise(0.0, 0.1, rate_axes=axes)
