"""The identification signal: a PRBS of doublets, axis by axis, known to the observer."""

import dataclasses

import numpy as np
import pytest

from dtdo_attitude.core.exceptions import ParameterError
from dtdo_attitude.core.excitation import PRBS, Excitation, ExcitationSpec
from dtdo_attitude.core.parameters import TABLE
from dtdo_attitude.live.loop import TickMonitor

MS = 1_000_000


def test_the_prbs_is_the_maximal_length_sequence_of_nine_bits():
    seq = np.array(PRBS)
    assert len(seq) == 511 and set(seq) == {-1.0, 1.0}
    assert (seq > 0).sum() == 256  # a maximal-length sequence: one more 1 than 0
    # Its periodic autocorrelation is 511 at lag 0 and -1 at every other lag.
    acf = [float(seq @ np.roll(seq, k)) for k in range(1, 511)]
    assert max(acf) == min(acf) == -1.0


def test_the_schedule_waits_then_excites_each_axis_in_turn_and_ends_by_itself():
    spec = ExcitationSpec(amplitude=0.2, duration=1.0, axes=(True, False, True), bit_time=0.01,
                          start_delay=0.5)
    exc = Excitation(spec, (0.3, 0.4, 0.05))
    assert exc.state == 'armed'
    ticks = np.arange(0, 3000, 10) * MS  # 3 s at 100 Hz from the first flying tick
    out = [exc.sample(t) for t in ticks]
    on = [(t, e) for t, e in zip(ticks, out) if e is not None]
    assert on[0][0] == 500 * MS and on[-1][0] == 2490 * MS  # 0.5 s wait, then 2 x 1 s
    roll = np.array([e for t, e in on if t < 1500 * MS])
    yaw = np.array([e for t, e in on if t >= 1500 * MS])
    assert np.all(np.abs(roll[:, 0]) == pytest.approx(0.06)) and not roll[:, 1:].any()
    assert np.all(np.abs(yaw[:, 2]) == pytest.approx(0.01)) and not yaw[:, :2].any()
    # Each bit is a doublet: no net impulse over any pair of ticks starting a bit.
    assert np.all(roll[0::2, 0] + roll[1::2, 0] == 0.0)
    assert exc.state == 'done' and exc.sample(5000 * MS) is None


@pytest.mark.parametrize('amplitude', [0.6, -0.1, 1.0])
def test_amplitudes_outside_zero_to_one_half_are_refused_with_the_value(amplitude):
    with pytest.raises(ParameterError, match=r'sysid\.amplitude: expected .*\[0, 0\.5\]'):
        TABLE['sysid.amplitude'].coerce(amplitude)
    with pytest.raises(ParameterError, match=rf'sysid\.amplitude: .* got {amplitude!r}'):
        ExcitationSpec(amplitude=amplitude)


def test_a_large_tracking_error_aborts_a_running_excitation_with_the_reason():
    exc = Excitation(ExcitationSpec(amplitude=0.1, start_delay=0.0, abort_error=0.1),
                     (1.0, 1.0, 1.0))
    assert exc.check((0.5, 0.0, 0.0)) is False  # armed: nothing to abort yet
    assert exc.sample(0) is not None and exc.state == 'running'
    assert exc.check((0.0, -0.15, 0.0)) is True
    assert exc.state == 'aborted' and '0.150 rad > sysid.abort_error 0.1' in exc.reason
    assert exc.sample(10 * MS) is None


def _loop(amplitude, airframe='hummingbird', duration=1.0):
    from dtdo_attitude.bench.liveloop import fly
    from dtdo_attitude.live.control_loop import LoopOptions
    from dtdo_attitude.params.scenario import load
    from dtdo_attitude.sim.sensor import TimingSpec

    s = load('airframe', {'fault.type': 'none', 'duration': 2.0 + 3.0 * duration,
                          'reference.amplitude': [0.0, 0.0, 0.0]}, airframe)
    opts = LoopOptions(sysid=ExcitationSpec(amplitude=amplitude, duration=duration,
                                            start_delay=1.0))
    estimates = []

    def record(loop):  # the observer's estimate after every tick
        step = loop.step

        def wrapped(*args):
            out = step(*args)
            estimates.append(loop.controller.status.d2_hat_command if loop.controller.status
                             else (0.0, 0.0, 0.0))
            return out
        loop.step = wrapped
    res = fly(s, TimingSpec(rate=250.0), opts, transport=0.003, controller=record)
    return res, np.array(estimates)


def test_the_tick_flies_the_signal_and_the_observer_takes_it_as_a_flown_command():
    res, estimates = _loop(0.2)
    loop, model = res.loop, res.loop.model
    on = np.any(res.excitation != 0.0, axis=1)
    t_on = res.t[on]
    assert t_on[0] == pytest.approx(1.0 + res.t[0], abs=0.011) and t_on[-1] < 4.1
    # Published torque = the law's + the signal: the last command on the timeline is it.
    flown = loop.controller.timeline._commands[-1]
    assert flown == pytest.approx(model.command_from_torque(res.torque[-1]), abs=1e-15)
    assert loop.excitation.state == 'done'
    values = loop.diagnostics(None, TickMonitor(0.01))[2]  # /diagnostics says so
    assert values['sysid'] == 'done' and 'sysid_reason' not in values
    limit = np.array(loop.controller.gains.command_limit)
    torque_limit = limit * np.array([model.arm_length] * 2 + [1])
    assert np.max(np.abs(res.excitation), axis=0) == pytest.approx(0.2 * torque_limit, rel=1e-9)
    # The observer does not take the known signal for a disturbance: its estimate during
    # the excitation stays under a tenth of the signal (20% of each axis' limit), where one
    # that took it for a disturbance would estimate the whole signal.
    during = estimates[on]
    assert np.all(np.max(np.abs(during), axis=0) < 0.1 * 0.2 * limit)
    # And the vehicle keeps flying its reference: the plant's truth stays near it.
    assert np.max(np.abs(res.error)) < 0.05


@pytest.mark.slow
@pytest.mark.parametrize('airframe', ['crazyflie', 'hummingbird', 'px4_sih'])
def test_every_airframe_keeps_flying_through_a_whole_excitation_at_one_fifth(airframe):
    # Each shipped file (physics only, gains auto), 4 s of PRBS per axis at 0.2 of the
    # command limit, Imu 250 Hz, the torque acting 3 ms after its tick: the plant's truth
    # stays within 0.05 rad of the reference on every axis, and the excitation runs to its
    # end on all three axes (no abort at its 0.2 rad bound).
    res, _ = _loop(0.2, airframe, duration=4.0)
    assert res.loop.excitation.state == 'done'
    on = np.any(res.excitation != 0.0, axis=0)
    assert np.all(on), on
    assert np.all(np.isfinite(res.error)) and np.max(np.abs(res.error)) < 0.05


def test_without_an_amplitude_nothing_is_added():
    res, _ = _loop(0.0)
    assert not res.excitation.any() and res.loop.excitation.state == 'done'


@pytest.mark.parametrize('limit,axes,named', [((0.0, 0.0, 0.0), (True, True, True),
                                               'roll, pitch, yaw'),
                                              ((0.3, 0.0, 0.05), (True, True, True), 'pitch')])
def test_an_axis_without_a_command_limit_refuses_the_excitation_with_the_reason(
        limit, axes, named):
    # The amplitude is a fraction of the limit: on gains: manual's default (no limit) the
    # excitation was zero, and said it ran (a PX4 SITL flight identified nothing).
    exc = Excitation(ExcitationSpec(amplitude=0.1, start_delay=0.0, axes=axes), limit)
    assert exc.state == 'refused' and not exc.active and exc.sample(0) is None
    assert exc.reason.startswith('sysid.amplitude 0.1: a fraction of command_limit') and \
        f'no limit) on {named};' in exc.reason


def test_diagnostics_carry_a_refused_excitation_and_its_reason():
    # A controller whose gains have no limit on pitch, flown with sysid.amplitude 0.1:
    # /diagnostics carries `sysid: refused` and the excitation's own reason.
    from dtdo_attitude.live.control_loop import ControlLoop, LoopOptions
    from dtdo_attitude.params.scenario import load

    s = load('airframe', {}, 'hummingbird')
    loop = ControlLoop(s.model, dataclasses.replace(s.gains, command_limit=(0.3, 0.0, 0.05)),
                       LoopOptions(sysid=ExcitationSpec(amplitude=0.1)))
    values = loop.diagnostics(None, TickMonitor(0.01))[2]
    assert values['sysid'] == 'refused'
    reason = values['sysid_reason']
    assert reason == loop.excitation.reason and 'on pitch;' in reason


def test_an_excitation_left_off_the_unlimited_axes_runs():
    exc = Excitation(ExcitationSpec(amplitude=0.1, start_delay=0.0, axes=(True, False, True)),
                     (0.3, 0.0, 0.05))
    assert exc.state == 'armed' and exc.sample(0) is not None
