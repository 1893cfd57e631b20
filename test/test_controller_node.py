"""In-process tests of ``dtdo_controller`` over real DDS (private context and domain)."""

import math
import os
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

from conftest import Feeder
from dtdo_attitude.ros import messages as m
from dtdo_attitude.ros.controller_node import ControllerNode
from dtdo_attitude.ros.plant_node import PlantNode
from dtdo_attitude.ros.reference_node import ReferenceNode

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _closed_loop(ros, use_observer, fault_time=4.0, duration=12.0):
    # On simulation time in lockstep: every period is flown however loaded the machine is.
    sim = [Parameter('use_sim_time', value=True)]
    plant = ros.add(PlantNode(context=ros.context, parameter_overrides=[
        Parameter('fault.onset_time', value=fault_time), Parameter('publish_clock', value=True)]))
    ctrl = ros.add(ControllerNode(context=ros.context, parameter_overrides=sim + [
        Parameter('use_observer', value=use_observer),
        Parameter('design.imu_rate', value=1000.0)]))  # the plant's Imu
    ros.add(ReferenceNode(context=ros.context, parameter_overrides=sim))
    errors = []
    probe = ros.node('probe')
    probe.create_subscription(Vector3Stamped, 'dtdo_controller/tracking_error',
                              lambda msg: errors.append((plant.plant.time,
                                                         *m.vector3_values(msg))), 100)
    assert ros.spin(120.0, until=lambda: plant.plant.time > duration)
    assert plant.lockstep.timeouts <= 3 and ctrl.monitor.missed == 0
    e = np.array(errors)
    post = e[e[:, 0] >= fault_time, 1:]
    assert len(post) > 0.95 * (duration - fault_time) / 0.01      # every period
    assert np.all(np.isfinite(e)) and np.max(np.abs(e[:, 1:])) < 0.5  # bounded
    return np.sqrt(np.mean(post ** 2, axis=0)), ctrl


@pytest.fixture(scope='module')
def loop_rms():
    from conftest import RosHarness
    out = {}
    for obs in (True, False):
        h = RosHarness()
        try:
            out[obs] = _closed_loop(h, obs)[0]
        finally:
            h.close()
    return out


def test_closed_loop_through_topics_meets_post_fault_accuracy(loop_rms):
    # The node's own design for the paper's vehicle (gains: auto), robust to 0.5 T0 of
    # unmodelled delay with a 1 kHz Imu: a1 = zeta = -0.7 with an 8 Hz Q-filter. Measured
    # 2.3e-4 / 2.3e-4 / 8.6e-4 rad; the paper's fault on yaw (125 rad/s^2 at its peak) costs
    # the most. The old hand-picked default (no filter) reached 5.6e-4 on yaw here but had a
    # delay margin of 0.47 T0, less than an in-process ROS loop's p99 transport (5 ms).
    rms = loop_rms[True]
    assert np.all(rms[:2] <= 5e-4) and rms[2] <= 1.2e-3, rms


def test_observer_is_at_least_20x_better_through_topics(loop_rms):
    ratio = loop_rms[False] / loop_rms[True]
    assert np.all(ratio >= 20.0), ratio


def test_stale_imu_gives_zero_torque_within_two_ticks_then_recovers(ros):
    ctrl = ros.add(ControllerNode(context=ros.context))
    feed = Feeder(ros)
    assert ros.spin(10.0, until=feed.flying)
    feed.imu_on = False
    stop = feed.last_imu
    ros.spin(5.0, until=lambda: ctrl.loop.faulted and feed.zeros_after(stop))
    zero = feed.zeros_after(stop)
    assert zero, 'no zero torque after the imu stopped'
    assert zero[0] - stop <= 0.05 + 2 * 0.01 + 0.005
    assert ctrl.loop.faulted
    feed.imu_on = True
    n = len(feed.torques)
    assert ros.spin(5.0, until=lambda: not ctrl.loop.faulted and len(feed.torques) > n
                    and feed.flying())


@pytest.mark.parametrize('corrupt,reason', [
    (lambda msg: setattr(msg.angular_velocity, 'y', math.nan), 'non_finite'),
    (lambda msg: setattr(msg.orientation, 'w', math.inf), 'non_finite'),
    (lambda msg: [setattr(msg.orientation, a, 0.0) for a in 'xyzw'], 'bad_quaternion_norm'),
    (lambda msg: setattr(msg.angular_velocity, 'x', 1e3), 'rate_implausible'),
])
def test_bad_imu_is_dropped_counted_and_does_not_touch_the_torque(ros, corrupt, reason):
    # No modelled input delay: the feeder's vehicle ignores the torque, and predicting it
    # 3 ms ahead would move the command with each tick's phase more than the check allows.
    ctrl = ros.add(ControllerNode(context=ros.context, parameter_overrides=[
        Parameter('use_observer', value=False), Parameter('model.input_delay', value=0.0)]))
    feed = Feeder(ros)
    assert ros.spin(10.0, until=lambda: ctrl.loop.gate.accepted >= 20 and feed.flying())
    steady = feed.torques[-1][1]
    for _ in range(5):
        feed.bad = corrupt  # the next sample is corrupt, the ones after it good again
        assert ros.spin(5.0, until=lambda: feed.bad is None)
        ros.spin(0.03)
    ros.spin(5.0, until=lambda: ctrl.loop.gate.dropped[reason] == 5)
    assert ctrl.loop.gate.dropped[reason] == 5
    after = np.array([tq for t, tq in feed.torques[-20:]])
    assert np.all(np.isfinite(after))
    # The steady command, or zero on a tick the machine stalled past the state timeout:
    # never anything a corrupt sample made (the tick flies the good samples beside it). The
    # feeder's vehicle ignores the torque while the loop predicts across each sample's age
    # with it, so the command moves by some percent with that age; a NaN, a 1e3 rad/s rate
    # or a zero quaternion that reached the law would move it by orders of magnitude (to the
    # command limit). A loaded machine ages the samples more: 20% was passed once.
    flown = after[np.any(after != 0.0, axis=1)]
    assert len(flown) >= 15
    assert np.all(np.abs(flown - np.array(steady)) <= 0.5 * np.abs(np.array(steady)) + 1e-9)


def test_an_imu_burst_is_taken_up_to_the_readers_depth_and_the_rest_counted(ros):
    from dtdo_attitude.ros.latest import WINDOW

    ctrl = ros.add(ControllerNode(context=ros.context))
    feed = Feeder(ros)
    assert ros.spin(10.0, until=lambda: ctrl.loop.gate.accepted >= 5)
    feed.imu_on = False
    ros.spin(0.05)  # the feeder's samples in flight arrive
    now = feed.node.get_clock().now().nanoseconds
    stamps = [now + 1000 * k for k in range(50)]  # 50 samples well inside one tick
    # Holding the tick's lock: no tick takes a sample in the middle of the burst (one did,
    # 1 run in 10, when a loaded machine stretched the 50 publishes over a tick).
    with ctrl._lock:
        accepted, received = ctrl.loop.gate.accepted, ctrl.imu_received
        superseded = ctrl.imu_superseded
        for ns in stamps:
            stamp = Time(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)
            msg = m.euler_imu_message(stamp, (0.05, -0.02, 0.01), (0, 0, 0))
            feed.pub_imu.publish(msg)
        time.sleep(0.05)  # delivered into the reader (DDS's own thread), still not taken
    ros.spin(5.0, until=lambda: ctrl.loop.imu_ns == stamps[-1] and
             ctrl.loop.gate.accepted > accepted)
    ros.spin(0.03)  # and a tick more: the samples taken are not taken again
    assert ctrl.loop.imu_ns == stamps[-1]
    assert ctrl.loop.gate.accepted - accepted == WINDOW  # the newest 32 decoded, not 50
    assert ctrl.imu_received - received == 50  # counted from the sequence numbers
    assert ctrl.imu_superseded - superseded == 50 - WINDOW


def _set(ros, name, values, kind=ParameterType.PARAMETER_DOUBLE_ARRAY):
    client = ros.nodes[-1].create_client(SetParameters, 'dtdo_controller/set_parameters')
    value = ParameterValue(type=kind)
    if kind == ParameterType.PARAMETER_DOUBLE_ARRAY:
        value.double_array_value = values
    elif kind == ParameterType.PARAMETER_STRING:
        value.string_value = values
    return ros.call(client, SetParameters.Request(
        parameters=[ParameterMsg(name=name, value=value)])).results[0]


def test_unstable_gain_is_rejected_with_spectral_radius_and_stable_change_applied(ros):
    ctrl = ros.add(ControllerNode(context=ros.context, parameter_overrides=[
        Parameter('gains', value='manual')]))
    feed = Feeder(ros)
    ros.node('param_client')
    assert ros.spin(10.0, until=feed.flying)
    result = _set(ros, 'zeta', [0.2, 0.2, 0.2])  # paper zeta: margin 0.08 T0 < 0.2 T0
    assert not result.successful
    assert 'spectral radius' in result.reason and '>= 1' in result.reason
    assert list(ctrl.get_parameter('zeta').value) == [-0.7, -0.7, -0.7]
    bad = _set(ros, 'discretization', 'tustin', ParameterType.PARAMETER_STRING)
    assert not bad.successful and 'discretization: expected one of euler, zoh' in bad.reason
    restarts = ctrl.loop.restarts
    ok = _set(ros, 'a1', [-0.8, -0.8, -0.8])  # radius 0.88 over inertia x[0.67, 1.5]
    assert ok.successful, ok.reason
    ros.spin(5.0, until=lambda: ctrl.loop.controller.gains.a1 == (-0.8, -0.8, -0.8))
    assert ctrl.loop.controller.gains.a1 == (-0.8, -0.8, -0.8)
    assert ctrl.loop.controller.observer.primed and ctrl.loop.restarts == restarts  # not reset
    # ... and it flies on with the new gain: a non-zero command after the change (not the
    # newest one alone: a machine stall of three ticks can make that a zero).
    n = len(feed.torques)
    assert ros.spin(5.0, until=lambda: any(tq != (0.0, 0.0, 0.0) for _, tq in feed.torques[n:]))


def test_with_gains_auto_a_designed_gain_is_refused_with_the_reason(ros):
    ctrl = ros.add(ControllerNode(context=ros.context))
    ros.spin(0.05)
    result = ctrl.set_parameters([Parameter('a1', value=[-0.6] * 3)])[0]
    assert not result.successful and 'gains is auto' in result.reason
    assert ctrl.loop.controller.gains.observer_bandwidth > 0.0  # the design's, not the default
    designed = ctrl.loop.controller.gains
    ok = ctrl.set_parameters_atomically([Parameter('gains', value='manual'),
                                         Parameter('a1', value=[-0.6] * 3),
                                         Parameter('zeta', value=[-0.6] * 3)])
    assert ok.successful, ok.reason
    feed = Feeder(ros)  # the swap happens on a tick
    assert ros.spin(10.0, until=lambda: ctrl.loop.controller.gains.a1 == (-0.6,) * 3)
    flown = ctrl.loop.controller.gains
    assert flown.zeta == (-0.6,) * 3
    assert ros.spin(10.0, until=lambda: feed.flying())  # and it flies them
    # to manual, the rest of the design stays: not the table's unfiltered observer
    assert flown.observer_bandwidth == designed.observer_bandwidth > 0.0


def test_lifecycle_without_autostart_waits_for_activation(ros):
    ctrl = ros.add(ControllerNode(context=ros.context, parameter_overrides=[
        Parameter('autostart', value=False)]))
    feed = Feeder(ros)
    ros.spin(0.3)
    assert not feed.torques
    ctrl.trigger_configure()
    ctrl.trigger_activate()
    assert ros.spin(10.0, until=lambda: feed.torques)
    ctrl.trigger_deactivate()
    n = len(feed.torques)
    ros.spin(0.3)
    assert len(feed.torques) <= n + 3  # what was in flight, then the final zero
    assert feed.torques[-1][1] == (0.0, 0.0, 0.0)


def test_tick_statistics_start_at_the_first_flight_and_survive_a_later_fault(ros):
    # Inputs already flowing when the controller activates: its first flying tick follows no
    # fault. The statistics used to restart at the first recovery from a fault instead, mid-
    # flight (a loaded soak counted 2988 of its 4121 ticks).
    ctrl = ros.add(ControllerNode(context=ros.context, parameter_overrides=[
        Parameter('autostart', value=False), Parameter('state_timeout', value=0.5)]))
    feed = Feeder(ros)
    ctrl.trigger_configure()
    assert ros.spin(10.0, until=lambda: ctrl.imu_received >= 10)  # taken, inactive: not flown
    ctrl.trigger_activate()
    assert ros.spin(10.0, until=feed.flying)
    assert ctrl.loop.faults == 0  # flying, with no fault before it
    assert ros.spin(10.0, until=lambda: ctrl.monitor.ticks >= 30)
    feed.imu_on = False  # an outage: zero torque, then a recovery
    assert ros.spin(10.0, until=lambda: ctrl.loop.faults == 1)
    before = ctrl.monitor.ticks
    feed.imu_on = True
    assert ros.spin(10.0, until=lambda: not ctrl.loop.faulted and feed.flying())
    assert ctrl.monitor.ticks > before  # counted on, not restarted


def test_on_the_steady_clock_the_tick_has_its_own_thread_and_a_tick_that_raises_stops_safe(ros):
    # The tick on a thread of its own (an rclpy timer's event waited in the executor's queue
    # behind the 1 kHz Imu); a failure there must leave zero torque and say so, not go quiet.
    import threading

    from diagnostic_msgs.msg import DiagnosticArray

    ctrl = ros.add(ControllerNode(context=ros.context))
    feed = Feeder(ros)
    assert ros.spin(10.0, until=feed.flying)
    assert [t.name for t in threading.enumerate()].count('tick') == 1
    diags = []
    feed.node.create_subscription(DiagnosticArray, '/diagnostics', lambda msg: diags.extend(
        s for s in msg.status if s.name.endswith('dtdo_controller: control loop')), 10)

    def broken(*args, **kwargs):
        raise ZeroDivisionError('a model the checks let through')
    with ctrl._lock:
        ctrl.loop.controller.command = broken
    assert ros.spin(10.0, until=lambda: ctrl.tick_error is not None and any(
        s.message.startswith('control loop stopped') for s in diags))
    assert ctrl.tick_error == 'ZeroDivisionError: a model the checks let through'
    assert ros.spin(5.0, until=lambda: feed.torques[-1][1] == (0.0, 0.0, 0.0))
    st = next(s for s in diags if s.message.startswith('control loop stopped'))
    assert st.level == m.LEVELS['ERROR'] and 'ZeroDivisionError' in st.message
    n = len(feed.torques)
    ros.spin(0.3)
    assert len(feed.torques) == n  # nothing flies after the zero


def test_a_live_sample_period_change_moves_the_tick_to_the_new_period(ros):
    import threading

    ctrl = ros.add(ControllerNode(context=ros.context))
    feed = Feeder(ros)
    assert ros.spin(10.0, until=feed.flying)
    client = feed.node.create_client(SetParameters, 'dtdo_controller/set_parameters')
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.02)
    resp = ros.call(client, SetParameters.Request(parameters=[
        ParameterMsg(name='sample_period', value=value)]))
    assert resp.results[0].successful, resp.results[0].reason
    assert ros.spin(10.0, until=lambda: ctrl.monitor.period == 0.02 and ctrl.monitor.ticks > 60)
    p50 = ctrl.monitor.percentile(50)
    assert p50 == pytest.approx(0.02, abs=2e-4)  # 50 Hz now (a 10 µs bin's upper edge)
    assert [t.name for t in threading.enumerate()].count('tick') == 1  # the old one ended
    assert feed.flying()


def test_an_excitation_a_vehicle_without_command_limits_cannot_fly_is_refused(ros):
    # gains: manual flies without a command limit by default; the amplitude is a fraction
    # of it: the request is refused with the reason, and the node flies on.
    ctrl = ros.add(ControllerNode(context=ros.context, parameter_overrides=[
        Parameter('gains', value='manual')]))
    ros.spin(0.05)
    result = ctrl.set_parameters([Parameter('sysid.amplitude', value=0.1)])[0]
    assert not result.successful
    assert 'no limit) on roll, pitch, yaw' in result.reason, result.reason
    assert ctrl.get_parameter('sysid.amplitude').value == 0.0
    ok = ctrl.set_parameters([Parameter('command_limit', value=[1.0, 1.0, 0.5])])[0]
    assert ok.successful, ok.reason  # the node still takes parameters


def _paper_file(folder, name, extra='', ixx='0.03'):
    src = open(os.path.join(ROOT, 'config', 'airframes', 'paper.yaml'), encoding='utf-8').read()
    path = folder / name
    path.write_text(src.replace('ixx: 0.03,', f'ixx: {ixx},') + extra)
    return str(path)


def test_apply_tuned_flies_a_file_on_trial_then_keeps_it_or_flies_the_old_gains_back(
        ros, tmp_path):
    from std_srvs.srv import Trigger

    sim = [Parameter('use_sim_time', value=True)]
    plant = ros.add(PlantNode(context=ros.context, parameter_overrides=[
        Parameter('publish_clock', value=True), Parameter('fault.onset_time', value=1e3)]))
    ctrl = ros.add(ControllerNode(context=ros.context, parameter_overrides=sim + [
        Parameter('tune.test_window', value=1.0), Parameter('tune.revert_error', value=0.02)]))
    ros.add(ReferenceNode(context=ros.context, parameter_overrides=sim))
    client = ros.node('tune_client').create_client(Trigger, 'dtdo_controller/apply_tuned')
    assert ros.spin(60.0, until=lambda: plant.plant.time > 1.0)
    empty = ros.call(client, Trigger.Request())
    assert not empty.success and empty.message.startswith('tune.file is empty')
    ctrl.set_parameters([Parameter('tune.file', value=str(tmp_path / 'missing.yaml'))])
    missing = ros.call(client, Trigger.Request())
    assert not missing.success and 'missing.yaml' in missing.message
    # A file whose roll inertia is 3% off: flown for the window, kept, and then the node's
    # parameters are the file's.
    ok_file = _paper_file(tmp_path, 'ok.yaml', ixx='0.031')
    ctrl.set_parameters([Parameter('tune.file', value=ok_file)])
    ok = ros.call(client, Trigger.Request())
    assert ok.success and 'model.ixx' in ok.message, ok.message  # and the file's limit
    assert ros.spin(60.0, until=lambda: ctrl.get_parameter('model.ixx').value == 0.031)
    assert ctrl.loop.trial.state == 'kept' and ctrl.loop.model.ixx == 0.031
    # the file's limit too (a designed parameter under gains auto: the trial checked it)
    assert ros.spin(5.0, until=lambda: list(ctrl.get_parameter('command_limit').value) ==
                    [30.0, 30.0, 30.0])
    # A file the live check finds unstable is refused with the reason, and nothing flies.
    ctrl.set_parameters([Parameter('tune.file', value=_paper_file(
        tmp_path, 'slow.yaml', '    gains: manual\n    a1: [0.97, 0.97, 0.97]\n'))])
    unstable = ros.call(client, Trigger.Request())
    assert not unstable.success and 'spectral radius 3.2' in unstable.message, unstable.message
    # A file that does worse than the bound (here 1e-5 rad, under what the erf's tracking
    # error reaches): the old gains fly again and the parameters never left them.
    before = ctrl.loop.controller.gains, ctrl.loop.model
    set_ = ctrl.set_parameters([Parameter('tune.revert_error', value=1e-5), Parameter(
        'tune.file', value=_paper_file(tmp_path, 'off.yaml', ixx='0.04'))])
    assert all(r.successful for r in set_), set_
    off = ros.call(client, Trigger.Request())
    assert off.success, off.message
    assert ros.spin(60.0, until=lambda: ctrl.loop.trial.state != 'testing')
    assert ctrl.loop.trial.state == 'reverted', ctrl.loop.trial.reason
    assert 'tune.revert_error 1e-05' in ctrl.loop.trial.reason
    assert ros.spin(5.0, until=lambda: (ctrl.loop.controller.gains, ctrl.loop.model) == before)
    assert ctrl.get_parameter('model.ixx').value == 0.031
    assert ctrl.trials.status()['tune.trial'] == 'reverted'
