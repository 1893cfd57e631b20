"""What the rotors deliver together (core/mixer.py): PX4's air-mode-off order, one kernel."""

import numpy as np
import pytest
from dtdo_attitude.core.airframe import GRAVITY
from dtdo_attitude.core.mixer import Mixer
from dtdo_attitude.params.scenario import load
from hypothesis import given, settings, strategies as st


def _mixer(airframe='crazyflie'):
    af = load('airframe', {}, airframe=airframe).airframe
    return Mixer(af), af


@pytest.mark.parametrize('airframe', ['crazyflie', 'hummingbird', 'px4_sih'])
def test_a_moment_inside_the_authority_is_delivered_exactly(airframe):
    mixer, af = _mixer(airframe)
    lx, ly, lz = af.moment_limits()
    for moment in [(0.5 * lx, 0.0, 0.0), (0.3 * lx, -0.3 * ly, 0.2 * lz), (0.0, 0.0, -0.9 * lz)]:
        assert mixer.deliverable(moment, 0.0, 0.0) == moment   # exact: not re-mixed
        f, saturated = mixer.allocate_one(moment, 0.0, 0.0)
        assert not saturated
        # the thrusts make the moment and hold hover (an independent check: A f)
        assert af.allocation @ f == pytest.approx([af.mass * GRAVITY, *moment], rel=1e-9)


def test_every_axis_at_its_own_limit_at_once_is_not_delivered_and_yaw_goes_first():
    mixer, af = _mixer()
    lx, ly, lz = af.moment_limits()
    got = mixer.deliverable((-lx, -ly, -lz), 0.0, 0.0)
    # on an X frame roll and pitch share every rotor: scaled down together (to about half,
    # a little more with the collective lowered to make room), and no room is left for yaw
    # (PX4's order with air-mode off)
    share = got[0] / -lx
    assert got[1] / -ly == pytest.approx(share, rel=1e-9)
    assert 0.5 <= share < 0.55
    assert got[2] == pytest.approx(0.0, abs=1e-12 * lz)
    # what is delivered is delivered again whole: within the rotors' range
    f, saturated = mixer.allocate_one(got, 0.0, 0.0)
    assert np.min(f) >= mixer.f_min - 1e-12 and np.max(f) <= mixer.f_max + 1e-12
    assert mixer.deliverable(got, 0.0, 0.0) == pytest.approx(got, rel=1e-9, abs=1e-15)


_SCALE = st.floats(-3.0, 3.0)


@settings(max_examples=200, deadline=None)
@given(st.tuples(_SCALE, _SCALE, _SCALE), st.floats(-1.2, 1.2), st.floats(-1.2, 1.2))
def test_the_runs_kernel_delivers_what_the_one_run_kernel_does(scale, roll, pitch):
    mixer, af = _mixer('px4_sih')
    moment = tuple(s * v for s, v in zip(scale, af.moment_limits()))
    one = mixer.deliverable(moment, roll, pitch)
    att = np.array([[roll, pitch, 0.0], [roll, pitch, 0.0]])
    many, whole = mixer.deliverable_array(np.array([moment, moment]), att)
    # delivered whole exactly where the one-run kernel passes the moment through
    assert bool(whole[0]) == (one == moment)
    assert many[0] == pytest.approx(one, rel=1e-12, abs=1e-15)
    assert many[1] == pytest.approx(one, rel=1e-12, abs=1e-15)
    # never more than asked, axis by axis, and never the other way (to rounding)
    limits = af.moment_limits()
    assert all(abs(g) <= abs(m) + 1e-12 * lim for g, m, lim in zip(one, moment, limits))
    assert all(g * np.sign(m) >= -1e-12 * lim for g, m, lim in zip(one, moment, limits))
