"""In-process tests of ``quad_plant_sim`` over real DDS: services, faults, paper mode."""

import threading
import time

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu
from std_srvs.srv import SetBool, Trigger

from dtdo_attitude.ros import messages as m
from dtdo_attitude.ros.controller_node import ControllerNode
from dtdo_attitude.ros.plant_node import PlantNode
from dtdo_attitude.ros.reference_node import ReferenceNode

HOLD = [Parameter('reference.type', value='hold'),
        Parameter('reference.amplitude', value=[0.1, -0.1, 0.05])]


def _recorder(ros, topic, kind=Vector3Stamped):
    out = []
    ros.nodes[-1].create_subscription(
        kind, topic, lambda msg: out.append((time.monotonic(), msg)),
        m.SENSOR_QOS if kind is Imu else 100)
    return out


def test_injected_step_fault_is_tracked_within_10_percent_in_under_200_ms(ros):
    ros.add(PlantNode(context=ros.context, parameter_overrides=[
        Parameter('fault.time_constant', value=0.0), Parameter('fault.magnitude',
                                                               value=[2.0, -1.5, 0.5]),
        Parameter('disturbance.enabled', value=False)]))
    ros.add(ControllerNode(context=ros.context))
    ros.add(ReferenceNode(context=ros.context, parameter_overrides=HOLD))
    ros.node('probe')
    est = _recorder(ros, 'dtdo_controller/disturbance_estimate')

    def settled():  # start-up (discovery, the hold's first transient) over: a condition, not
        return len(est) >= 20 and np.max(np.abs(  # a fixed spin, so that load only slows it
            [m.vector3_values(e) for _, e in est[-20:]])) < 1e-3
    assert ros.spin(20.0, until=settled)
    client = ros.nodes[-1].create_client(Trigger, 'quad_plant_sim/inject_fault')
    t_inject = time.monotonic()
    resp = ros.call(client, Trigger.Request())
    assert resp.success and 'additive fault [2.0, -1.5, 0.5]' in resp.message
    assert ros.spin(20.0, until=lambda: sum(t > t_inject for t, _ in est) >= 100)  # ~1 s
    final = np.array([2.0, -1.5, 0.5])
    values = np.array([m.vector3_values(e) for _, e in est])
    times = np.array([t for t, _ in est])
    inside = np.all(np.abs(values - final) <= 0.1 * np.abs(final), axis=1)
    after = np.flatnonzero(times > t_inject)
    first = next(i for i in after if inside[i])
    assert times[first] - t_inject < 0.2
    # ... and it stays there: a late tick on a busy machine may spike one sample, no more.
    assert inside[first:].mean() > 0.97
    clear = ros.nodes[-1].create_client(Trigger, 'quad_plant_sim/clear_fault')
    assert ros.call(clear, Trigger.Request()).success
    assert ros.spin(10.0, until=lambda: np.max(np.abs(m.vector3_values(est[-1][1]))) < 0.05)


def test_bad_requests_and_parameters_fail_with_a_reason_and_the_plant_keeps_running(ros):
    plant = ros.add(PlantNode(context=ros.context, parameter_overrides=[
        Parameter('fault.type', value='none')]))
    ros.node('probe')
    imu = _recorder(ros, 'imu', Imu)
    inject = ros.nodes[-1].create_client(Trigger, 'quad_plant_sim/inject_fault')
    resp = ros.call(inject, Trigger.Request())
    assert not resp.success and 'fault.type is none' in resp.message
    setp = ros.nodes[-1].create_client(SetParameters, 'quad_plant_sim/set_parameters')

    def set_param(name, **value):
        v = ParameterValue(**value)
        return ros.call(setp, SetParameters.Request(
            parameters=[ParameterMsg(name=name, value=v)])).results[0]

    r = set_param('fault.type', type=ParameterType.PARAMETER_STRING, string_value='melted')
    assert not r.successful and 'fault.type: expected one of' in r.reason
    r = set_param('model.ixx', type=ParameterType.PARAMETER_DOUBLE, double_value=-1.0)
    assert not r.successful
    r = set_param('fault.type', type=ParameterType.PARAMETER_STRING,
                  string_value='loss_of_effectiveness')
    assert not r.successful and 'fractions in [0, 1]' in r.reason  # magnitude is 5, 5, 5
    r = set_param('fault.magnitude', type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                  double_array_value=[0.5, 0.0, 0.0])
    assert r.successful
    r = set_param('fault.type', type=ParameterType.PARAMETER_STRING,
                  string_value='loss_of_effectiveness')
    assert r.successful
    assert ros.call(inject, Trigger.Request()).success
    assert type(plant.plant.fault).__name__ == 'LossOfEffectiveness'
    n = len(imu)
    assert ros.spin(10.0, until=lambda: len(imu) > n + 100)  # still running


def test_reset_and_disturbance_switch(ros):
    plant = ros.add(PlantNode(context=ros.context, parameter_overrides=[
        Parameter('initial.attitude', value=[0.2, 0.0, 0.0])]))
    ros.node('probe')
    assert ros.spin(10.0, until=lambda: plant.plant.time > 0.2)
    off = ros.nodes[-1].create_client(SetBool, 'quad_plant_sim/enable_disturbance')
    assert ros.call(off, SetBool.Request(data=False)).message == 'disturbance disabled'
    assert type(plant.plant.disturbance).__name__ == 'NoDisturbance'
    reset = ros.nodes[-1].create_client(Trigger, 'quad_plant_sim/reset')
    assert ros.call(reset, Trigger.Request()).success
    assert plant.plant.time < 0.05
    assert abs(plant.truth()[2][0] - 0.2) < 1e-3


def test_paper_mode_reproduces_the_paper_loop_through_topics(ros):
    plant = ros.add(PlantNode(context=ros.context, parameter_overrides=[
        Parameter('mode', value='paper'), Parameter('fault.onset_time', value=2.0)]))
    ctrl = ros.add(ControllerNode(context=ros.context, parameter_overrides=[
        Parameter('gains', value='manual'),
        Parameter('a1', value=[0.02] * 3), Parameter('zeta', value=[0.2] * 3),
        Parameter('discretization', value='euler'),
        Parameter('model.input_delay', value=0.0),  # the paper's loop: U(k) acts at k
        Parameter('stability_check.plant', value='euler'),
        Parameter('stability_check.delay', value=0.0),
        # Recovery is a rigid-body law (body moments); the paper's model takes moments as
        # Euler-angle accelerations, and recovery engaged on it lost the vehicle past 1 rad.
        Parameter('recovery.enabled', value=False)]))
    ros.add(ReferenceNode(context=ros.context))
    ros.node('probe')
    err = []
    ros.nodes[-1].create_subscription(  # with the paper plant's own time (it steps once per
        Vector3Stamped, 'dtdo_controller/tracking_error',  # command) and the tick's stamp
        lambda msg: err.append((plant.plant.time, m.stamp_nanoseconds(msg.header.stamp) * 1e-9,
                                *m.vector3_values(msg))), 100)
    # Until 6 s of the plant's time and 200 flown periods after 3 s: on a loaded machine a
    # period whose Imu came late is held, not flown (no tracking error), so count, don't time.
    flown = ros.spin(120.0, until=lambda: plant.plant.time > 6.0 and sum(
        1 for row in err if row[0] > 3.0) > 200)
    assert flown, (f'plant t {plant.plant.time:.2f} s, {len(err)} flown, imu dropped '
                   f'{dict(ctrl.loop.gate.dropped)}, missed ticks {ctrl.loop.monitor.missed}')
    e = np.array(err)
    e = e[e[:, 0] > 3.0]
    # The plant steps T0 per command, the reference follows the wall clock: a tick the loaded
    # machine delayed by a period (two busy cores: 1-3 in 300) shifts the reference a step
    # against the plant, and the tracking error jumps for a few steps. Those steps are
    # counted and left out; the paper's own loop is reproduced exactly offline (test_simulate).
    late = np.concatenate([[False], np.diff(e[:, 1]) > 1.5 * 0.01])
    shifted = np.convolve(late, np.ones(4), mode='full')[:len(late)] > 0  # it and 3 after
    post = e[~shifted, 2:]
    assert np.all(np.isfinite(e[:, 2:])) and len(post) > 0.8 * len(e) > 160, late.sum()
    # 2e-5 offline. Without the observer the paper's loop stays above 2.6e-3.
    assert np.max(np.sqrt(np.mean(post ** 2, axis=0))) < 1e-3


def test_the_true_attitude_is_broadcast_on_tf_from_world_to_the_namespaced_body_frame(ros):
    # Foxglove's 3D panel and RViz draw the vehicle from /tf: world -> uav7/base_link, with the
    # rotation of the Imu's (noise-free) orientation at the nearest stamp (the truth is stamped
    # at the plant's own time, the Imu at each sample's instant: at most 1 ms apart).
    from tf2_msgs.msg import TFMessage
    from geometry_msgs.msg import WrenchStamped

    from dtdo_attitude.params.nodes import NODES
    from dtdo_attitude.params.scenario import load_airframe
    from dtdo_attitude.ros.soak import _overrides

    names = {p.name for p in NODES['quad_plant_sim'][1]}
    ros.add(PlantNode(context=ros.context, namespace='uav7', parameter_overrides=_overrides(
        load_airframe('crazyflie'), names, [Parameter('disturbance.enabled', value=False)])))
    probe = ros.node('probe')
    tfs, imus = [], {}
    probe.create_subscription(TFMessage, '/tf', tfs.append, m.TF_QOS)
    probe.create_subscription(Imu, 'uav7/imu', lambda msg: imus.setdefault(
        m.stamp_nanoseconds(msg.header.stamp), msg), m.SENSOR_QOS)
    pub = probe.create_publisher(WrenchStamped, 'uav7/torque_command', m.RELIABLE_QOS)

    sent = [0.0]

    def push():  # a small roll and yaw moment at 100 Hz, so that the attitude moves
        if time.monotonic() - sent[0] >= 0.01:
            sent[0] = time.monotonic()
            pub.publish(m.wrench_stamped(probe.get_clock().now().to_msg(), (2e-6, 0.0, 1e-6)))
        return len(tfs) >= 50
    assert ros.spin(10.0, push)
    matched = 0
    stamps = np.array(sorted(imus))
    for msg in tfs:
        (t,) = msg.transforms
        assert (t.header.frame_id, t.child_frame_id) == ('world', 'uav7/base_link')
        q = t.transform.rotation
        at = m.stamp_nanoseconds(t.header.stamp)
        near = stamps[np.argmin(np.abs(stamps - at))]
        if abs(near - at) <= 1_000_000:  # best-effort Imu: most samples, not all
            o = imus[int(near)].orientation
            # a slow rotation (0.2 rad/s at most here): the same attitude within 1 ms of it
            assert np.allclose([q.x, q.y, q.z, q.w], [o.x, o.y, o.z, o.w], atol=1e-4)
            assert imus[int(near)].header.frame_id == 'uav7/base_link'
            matched += 1
    assert matched >= 20
    last = tfs[-1].transforms[0].transform.rotation
    assert abs(last.w) < 1.0 - 1e-9  # it really rotated


def test_a_250_hz_imu_is_stamped_at_its_own_instants_and_the_plant_wakes_for_them(ros):
    # An ideal Imu below physics_rate: the node wakes once per Imu period and integrates to
    # now, each command from the instant it arrived; every sample is stamped with the
    # instant it measured, 4 ms apart on the plant's time.
    from geometry_msgs.msg import WrenchStamped

    from dtdo_attitude.params.nodes import NODES
    from dtdo_attitude.params.scenario import load_airframe
    from dtdo_attitude.ros.soak import _overrides

    names = {p.name for p in NODES['quad_plant_sim'][1]}
    plant = ros.add(PlantNode(context=ros.context, parameter_overrides=_overrides(
        load_airframe('crazyflie'), names, [Parameter('imu_rate', value=250.0),
                                            Parameter('disturbance.enabled', value=False)])))
    probe = ros.node('probe')
    imus = _recorder(ros, 'imu', Imu)
    applied = _recorder(ros, 'quad_plant_sim/applied_torque', WrenchStamped)
    pub = probe.create_publisher(WrenchStamped, 'torque_command', m.RELIABLE_QOS)
    sent = [0.0]
    stamps = {}

    def push():  # a small roll moment at 100 Hz, each its own value
        if time.monotonic() - sent[0] >= 0.01:
            sent[0] = time.monotonic()
            k = len(stamps) + 1
            stamp = probe.get_clock().now().to_msg()
            stamps[k] = m.stamp_nanoseconds(stamp)
            pub.publish(m.wrench_stamped(stamp, (2e-6 * k, 0.0, 0.0)))
        return len(imus) >= 250
    assert ros.spin(30.0, push)
    gaps = np.diff([m.stamp_nanoseconds(msg.header.stamp) for _, msg in imus]) * 1e-9
    # 250 Hz, not 1 kHz; the instants exactly 4 ms apart, the clocks read beside them to µs
    assert np.all(np.abs(gaps - 0.004) < 1e-4), gaps
    assert plant.commands > 20 and plant.truth()[1][0] > 1e-3  # the moment acted
    # Each command as flown: its torque, stamped when it began to act, after it was sent
    # and before the plant's clock had gone on by more than the callback's wait.
    assert ros.spin(5.0, until=lambda: len(applied) >= plant.commands)
    for received, msg in applied:
        k = round(msg.wrench.torque.x / 2e-6)
        acted = m.stamp_nanoseconds(msg.header.stamp)
        assert msg.header.frame_id == 'base_link' and msg.wrench.torque.y == 0.0
        assert 0 < acted - stamps[k] < 0.2e9, (k, acted - stamps[k])
    acts = [m.stamp_nanoseconds(msg.header.stamp) for _, msg in applied]
    assert np.all(np.diff(acts) > 0)


def test_imu_timing_parameters_shape_the_stream_as_configured(ros):
    # 100 Hz with 5% drops, bursts of 2 and 3 ms latency (seeded): samples come in pairs,
    # stamped at their own instants, the stamp behind the arrival by the latency at least.
    plant = ros.add(PlantNode(context=ros.context, parameter_overrides=[
        Parameter('imu_rate', value=100.0), Parameter('imu_drop', value=0.05),
        Parameter('imu_burst', value=2), Parameter('imu_latency', value=0.003),
        Parameter('disturbance.enabled', value=False)]))
    imus = _recorder(ros, 'imu', Imu)
    assert ros.spin(20.0, until=lambda: len(imus) >= 120)
    stamps = np.array([m.stamp_nanoseconds(msg.header.stamp) for _, msg in imus]) * 1e-9
    gaps = np.diff(stamps)
    assert np.all(gaps > 0.0) and np.all(np.abs(gaps / 0.01 - np.round(gaps / 0.01)) < 0.01)
    assert np.sum(np.round(gaps / 0.01) >= 2) >= 1  # a drop (5% of 120: a few)
    arrivals = np.array([t for t, _ in imus])
    assert np.median(np.diff(arrivals)[::2]) < 0.003  # the second of a pair right after it
    assert plant.stream.sensor.dropped >= 1


def test_a_diverged_vehicle_is_reported_and_the_plant_keeps_running(ros):
    # Found beside a heavy load: the paper's fragile gains diverged through ROS, and the
    # Euler angles' math.sin(inf) raised out of the command callback (a dead plant process).
    plant = ros.add(PlantNode(context=ros.context, parameter_overrides=[
        Parameter('mode', value='paper')]))
    plant.plant.attitude = np.array([[np.inf, 0.0, 0.0]])
    plant._publish_paper(0)
    assert plant.diverged
    ros.node('probe')
    reset = ros.nodes[-1].create_client(Trigger, 'quad_plant_sim/reset')
    assert ros.call(reset, Trigger.Request()).success and not plant.diverged
    imus = _recorder(ros, 'imu', Imu)
    assert ros.spin(10.0, until=lambda: len(imus) > 5)  # publishing again (the heartbeat)


def test_real_time_physics_runs_on_its_own_thread_and_a_step_that_raises_is_reported(ros):
    # One wake-up per Imu on a thread of its own (an rclpy timer wakes rclpy's timer thread
    # and then the executor's); a step that raises there must not die silently.
    from diagnostic_msgs.msg import DiagnosticArray

    plant = ros.add(PlantNode(context=ros.context, parameter_overrides=[
        Parameter('disturbance.enabled', value=False)]))
    assert plant._physics is not None and plant._physics.running
    assert 'physics' in [t.name for t in threading.enumerate()]
    probe = ros.node('probe')
    imus = _recorder(ros, 'imu', Imu)
    assert ros.spin(10.0, until=lambda: len(imus) > 50 and plant.plant.time > 0.05)

    def broken(*args, **kwargs):
        raise FloatingPointError('overflow in the rotor speeds')
    with plant._lock:
        plant.plant.advance = broken
    diags = []
    probe.create_subscription(DiagnosticArray, '/diagnostics', lambda msg: diags.extend(
        s for s in msg.status if s.name.endswith('quad_plant_sim: plant')), 10)
    assert ros.spin(10.0, until=lambda: plant.physics_error is not None and any(
        s.message.startswith('physics stopped') for s in diags))
    assert plant.physics_error == 'FloatingPointError: overflow in the rotor speeds'
    st = next(s for s in diags if s.message.startswith('physics stopped'))
    assert st.level == m.LEVELS['ERROR']
    assert not plant._physics.running
    reset = probe.create_client(Trigger, 'quad_plant_sim/reset')
    assert ros.call(reset, Trigger.Request()).success  # the node still serves
