"""The real-time plant's event stream: when a command acts, what each sample holds."""

import numpy as np
import pytest

from dtdo_attitude.params.scenario import from_values, load_values
from dtdo_attitude.sim import build
from dtdo_attitude.sim.stream import ImuStream


def _plant():
    values = load_values('paper')
    values.update({'duration': 0.0, 'plant': 'continuous', 'disturbance.enabled': False,
                   'fault.type': 'none'})
    return build.plant(from_values(values))


@pytest.mark.parametrize('at, acts', [(0.0034, 0.004), (0.004, 0.004), (0.0040000001, 0.004),
                                      (0.0, 0.0), (-1.0, 0.0)])
def test_a_command_acts_from_the_first_step_boundary_at_or_after_it_and_says_which(at, acts):
    stream = ImuStream(_plant())
    assert stream.command(at, (0.5, 0.0, 0.0)) == pytest.approx(acts, abs=1e-12)


def test_the_instant_returned_is_the_one_the_plant_flies_the_command_from():
    # The stream with a command at 3.4 ms against the same plant stepped by hand with the
    # command switched on at 4 ms: the same rates to rounding.
    stream, plant = ImuStream(_plant()), _plant()
    acts = stream.command(0.0034, (0.5, -0.2, 0.1))
    stream.advance_to(0.010)
    for k in range(10):
        plant.advance((0.5, -0.2, 0.1) if k * 1e-3 >= acts - 1e-12 else (0.0, 0.0, 0.0), 1e-3)
    np.testing.assert_allclose(stream.plant.rates, plant.rates, rtol=0, atol=1e-12)
    assert np.abs(plant.rates).max() > 1e-4  # the command acted
