"""
Randomized fault-injection soak of the live loop: controller, plant and reference on real DDS.

A seeded driver throws, at random, what an integrator's stack throws at the
controller: corrupt Imu messages (NaN, a bad quaternion, implausible rates, a
stamp an hour off), references that are NaN, far off or stamped on another
clock, Imu gaps (the plant stops publishing for 30 ms to 1 s), valid and
invalid parameter changes, and the plant's fault, disturbance and reset
services. The controller runs in its own process, started as ``ros2 run
dtdo_attitude controller --ros-args --params-file config/airframes/NAME.yaml``
would start it; the plant, the reference and the driver share the soak's
process. The vehicle is an airframe file's rigid body (``px4_sih`` by default:
1 kg, 50 ms motors, a mixer with rotor limits) under an additive moment fault of
6.7 % (roll, pitch) and 3.3 % (yaw) of each axis's authority. The paper's Euler
model is no vehicle to soak: it has no meaning beyond pitch ±90°, and a blind
second with the fault acting tumbles the vehicle through it (the paper's
coupled Euler equations, with the moments read as Euler-angle accelerations,
then differ from any rigid body's). Every tick it checks the invariant:

- the torque never exceeds the command limit (``l U`` for roll and pitch, ``U`` yaw);
- the attitude error (the angle from the reference attitude to the vehicle's) stays
  below ``error_bound`` whenever the inputs have been valid for ``settle`` seconds (no
  bad input, gap, reset or parameter change);
- no node dies: the controller's process stays up and exits 0 with no FATAL line on
  SIGINT at the end, and no callback of the in-process nodes (nor the plant's physics
  thread) raises.

The controller's own figures (tick periods over the whole run, drops by cause,
recovery counts) come from its last ``/diagnostics``. Beside them stands this
machine's timing floor: the periods of a bare 100 Hz ``time.sleep`` loop in a
third process over the same minutes (:func:`~dtdo_attitude.bench.perf.sleep_loop_jitter`).
It prints or returns its figures; ``test_soak.py`` runs a short one in CI and
``dtdo bench soak --minutes N`` a long one.
"""

import os
import random
import subprocess
import tempfile
import time
from collections import deque

import numpy as np

from .entry import NODE_COMMAND

HOLD = (0.1, -0.1, 0.05)
FAULT = (2.0 / 30.0, -2.0 / 30.0, 1.0 / 30.0)  # additive, fraction of each axis's limit


def _overrides(values, names, extra=()):
    from rclpy.parameter import Parameter

    return [Parameter(k, value=[float(x) for x in v] if isinstance(v, (tuple, list)) else v)
            for k, v in values.items() if k in names] + list(extra)


def _airframe_file(airframe):
    from ..params.scenario import config_dir

    if os.path.isfile(airframe):
        return os.path.abspath(airframe)
    return os.path.join(config_dir(), 'airframes', f'{airframe}.yaml')


def _controller_status(values):
    """Return the soak's figures from the controller's ``/diagnostics`` key-values."""
    def num(key):
        v = values.get(key)
        return None if v in (None, 'n/a') else float(v)

    def causes(prefix):
        return {k[len(prefix):]: int(v) for k, v in values.items()
                if k.startswith(prefix) and int(v)}

    return {'ticks': num('ticks'), 'tick_p50_ms': num('period_p50_ms'),
            'tick_p99_ms': num('period_p99_ms'), 'tick_max_ms': num('period_max_ms'),
            'missed_ticks': num('missed_ticks'),
            'imu_dropped': causes('imu_dropped.'),
            'reference_dropped': causes('reference_dropped.'),
            'predicted_ticks': num('predicted_ticks'), 'stale_events': num('stale_events'),
            'observer_restarts': num('observer_restarts'),
            'recovery_engagements': num('recovery_engagements'),
            'recovery_ticks': num('recovery_ticks'),
            'cpu_per_tick_p50_us': num('cpu_per_tick_p50_us'),
            'parameter_checks': num('parameter_checks'),
            'parameter_check_max_ms': num('parameter_check_max_ms'),
            'thread_priority': num('thread_priority')}


def run_soak(seconds=60.0, seed=0, error_bound=0.05, settle=1.5, domain=None,
             airframe='px4_sih', startup_timeout=40.0, thread_priority=0):
    """
    Soak for ``seconds`` on ``airframe``; return a dict of counts, violations, percentiles.

    ``startup_timeout`` (s) bounds the controller process's start-up (imports,
    discovery, its first torque); the soak's clock starts at that first torque.
    ``thread_priority`` is the controller's parameter of that name (0: normal
    scheduling; the machine floor's loop always runs at normal scheduling).
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Vector3Stamped, WrenchStamped
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from sensor_msgs.msg import Imu
    from std_msgs.msg import Int64MultiArray
    from std_srvs.srv import SetBool, Trigger

    from . import messages as m
    from .ros_bench import _env, _floor, _floor_process, popen
    from ..core.euler import quaternion_from_euler
    from ..params.nodes import NODES
    from ..params.scenario import build_core, load_airframe, resolve
    from .plant_node import PlantNode
    from .reference_node import ReferenceNode

    from ..core.exceptions import ParameterError

    if not (isinstance(thread_priority, int) and 0 <= thread_priority <= 99):
        raise ParameterError(f'thread_priority: expected an integer in [0, 99], '
                             f'got {thread_priority!r}')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rng = random.Random(seed)
    domain = domain if domain is not None else 60 + seed % 40
    path = _airframe_file(airframe)
    given = load_airframe(path)  # only the file's keys go to the nodes
    values = resolve({**given, 'gains': 'auto'})  # as the node flies it: designed
    model, designed = build_core(values)
    limit = designed.command_limit
    torque_limit = np.array(model.torque(limit)) * (1 + 1e-9)
    log = tempfile.TemporaryFile('w+')  # a pipe could fill and block the controller
    ctrl_proc = popen(
        [*NODE_COMMAND, 'controller', '--ros-args',
         '--params-file', path, '-p', f'thread_priority:={thread_priority}'],
        env=_env(domain), stdout=log, stderr=subprocess.STDOUT,
        text=True)
    floor_proc = None
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    executor = EventsExecutor(context=ctx)
    plant_names = {p.name for p in NODES['quad_plant_sim'][1]}
    try:
        plant = PlantNode(context=ctx, parameter_overrides=_overrides(given, plant_names, [
            Parameter('fault.type', value='additive'),
            Parameter('fault.magnitude', value=[f * c for f, c in zip(FAULT, limit)]),
            Parameter('fault.time_constant', value=0.3)]))
        ref = ReferenceNode(context=ctx, parameter_overrides=[
            Parameter('reference.type', value='hold'),
            Parameter('reference.amplitude', value=list(HOLD))])
    except BaseException:  # never leave the controller's process behind
        _interrupt(ctrl_proc)
        rclpy.try_shutdown(context=ctx)
        raise
    driver = rclpy.create_node('soak_driver', context=ctx)
    nodes = [plant, ref, driver]
    for n in nodes:
        executor.add_node(n)
    q_ref = np.array(quaternion_from_euler(*HOLD))
    a1 = designed.a1[0]
    pub_imu = driver.create_publisher(Imu, 'imu', m.SENSOR_QOS)
    pub_ref = driver.create_publisher(Vector3Stamped, 'attitude_reference', m.RELIABLE_QOS)
    param_client = AsyncParameterClient(driver, 'dtdo_controller')
    clients = {name: driver.create_client(kind, f'quad_plant_sim/{name}')
               for name, kind in (('inject_fault', Trigger), ('clear_fault', Trigger),
                                  ('reset', Trigger), ('enable_disturbance', SetBool))}
    flying = []
    stats = {'torques': 0, 'torques_flying': 0, 'first_flight_s': None,
             'torque_violations': 0, 'error_checks': 0, 'error_violations': 0,
             'max_valid_error': 0.0, 'max_torque_ratio': 0.0, 'events': {}}
    last_event = [time.monotonic()]
    status, mode = {}, [0]  # the controller's last diagnostics; its last tick's flag

    trace = deque(maxlen=400)  # (t, error, recovering, body rates) of the last 4 s
    start = None

    def error_now():
        # The physical error: the angle of the rotation from the reference attitude to the
        # vehicle's (an Euler difference would count the second ZYX solution of the same
        # attitude, or a whole turn, as an error).
        q = plant.truth()[0]
        return 2.0 * float(np.arccos(min(1.0, abs(float(np.dot(q, q_ref))))))

    def on_torque(msg):
        if start is None:
            first.append(1)  # start-up: the soak's clock starts at the first torque
            return
        tq = np.abs(m.wrench_torque(msg))
        stats['torques'] += 1
        if flying:  # the controller's tick statistics count from its first flying tick
            stats['torques_flying'] += 1
        if stats['torques'] % 10 == 0:
            trace.append((round(time.monotonic() - start, 2), round(error_now(), 4),
                          mode[0] == 3, [round(v, 3) for v in plant.truth()[1]]))
        stats['max_torque_ratio'] = max(stats['max_torque_ratio'],
                                        float(np.max(tq / torque_limit)))
        if np.any(tq > torque_limit):
            stats['torque_violations'] += 1
        if time.monotonic() - last_event[0] > settle:
            err = error_now()
            stats['error_checks'] += 1
            stats['max_valid_error'] = max(stats['max_valid_error'], err)
            if err > error_bound:
                stats['error_violations'] += 1
                if stats['error_violations'] == 1:
                    stats['first_violation'] = {
                        't': round(time.monotonic() - start, 3), 'error': err,
                        'plant_attitude': list(plant.truth()[2]),
                        'controller_flag': mode[0],
                        'recent_events': list(recent), 'trace': list(trace)}

    def on_diagnostics(msg):
        for st in msg.status:
            if st.name.endswith('dtdo_controller: control loop'):
                status.clear()
                status.update({kv.key: kv.value for kv in st.values})

    def on_inputs(msg):
        mode[0] = int(msg.data[3])
        if mode[0] and not flying and start is not None:
            flying.append(1)
            stats['first_flight_s'] = round(time.monotonic() - start, 3)

    first = []
    driver.create_subscription(WrenchStamped, 'torque_command', on_torque, 100)
    driver.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    driver.create_subscription(Int64MultiArray, 'dtdo_controller/loop_inputs', on_inputs, 10)
    publish = plant._publish_imu
    gap = {'until': 0.0}

    def gated_publish(*sample):  # an Imu gap: the plant keeps flying, its Imu goes quiet
        if time.monotonic() >= gap['until']:
            publish(*sample)

    plant._publish_imu = gated_publish

    recent = []

    def event(name):
        stats['events'][name] = stats['events'].get(name, 0) + 1
        last_event[0] = time.monotonic()
        recent.append((round(last_event[0] - start, 3), name))
        del recent[:-6]

    def bad_imu():
        now = driver.get_clock().now()
        msg = m.euler_imu_message(now.to_msg(), plant.truth()[2], (0.0, 0.0, 0.0))
        kind = rng.choice(['nan', 'norm', 'rate', 'stamp'])
        if kind == 'nan':
            msg.angular_velocity.y = float('nan')
        elif kind == 'norm':
            msg.orientation.w = 3.0
        elif kind == 'rate':
            msg.angular_velocity.x = 1e4
        else:
            msg.header.stamp.sec += 3600
        pub_imu.publish(msg)
        event(f'bad_imu.{kind}')

    def bad_reference():
        now = driver.get_clock().now().nanoseconds
        kind = rng.choice(['nan', 'old', 'future', 'zero_clock', 'far'])
        msg = m.vector3_stamped(driver.get_clock().now().to_msg(), HOLD)
        stamp = {'old': now - 10 * 10 ** 9, 'future': now + 3600 * 10 ** 9,
                 'zero_clock': 5 * 10 ** 9}.get(kind, now)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10 ** 9)
        if kind == 'nan':
            msg.vector.x = float('nan')
        elif kind == 'far':
            msg.vector.x = 1e3
        pub_ref.publish(msg)
        event(f'bad_reference.{kind}')

    def parameter():
        good = rng.random() < 0.5
        if good:  # the design's gains, flown as manual ones, a little slower or faster
            g = a1 + rng.choice([-0.05, 0.0, 0.05])
            params = [Parameter('gains', value='manual'), Parameter('a1', value=[g] * 3),
                      Parameter('zeta', value=[g] * 3),
                      Parameter('lag_compensation', value=designed.lag_compensation),
                      Parameter('observer.bandwidth', value=designed.observer_bandwidth),
                      Parameter('command_limit', value=list(limit))]
        else:
            params = rng.choice([[Parameter('zeta', value=[1.5, 0.2, 0.2])],
                                 [Parameter('model.ixx', value=3.0 * values['model.ixx'])],
                                 [Parameter('a1', value=[0.02] * 3),
                                  Parameter('zeta', value=[0.2] * 3)],
                                 [Parameter('sample_period', value=-1.0)]])
        # Through the node's service, all or nothing, as a careful integrator sets a gain pair:
        # rclpy's set_parameters calls the node once per parameter, so the first of a pair can
        # be accepted while the second is refused (a1 = 0.02 flew with zeta unchanged after
        # "refused a1+zeta").
        label = f'parameter.{"valid" if good else "invalid"}.{"+".join(p.name for p in params)}'

        def done(future):
            ok = future.result() is not None and future.result().result.successful
            key = f'{label}.{"accepted" if ok else "refused"}'
            stats['events'][key] = stats['events'].get(key, 0) + 1

        param_client.set_parameters_atomically(params, done)
        event(label)

    def service():
        name = rng.choice(['inject_fault', 'clear_fault', 'reset', 'enable_disturbance'])
        client = clients[name]
        request = client.srv_type.Request()
        if name == 'enable_disturbance':
            request.data = rng.random() < 0.5
        client.call_async(request)
        event(f'service.{name}')

    def imu_gap():
        length = rng.choice([0.03, 0.2, 1.0])
        gap['until'] = time.monotonic() + length
        event(f'imu_gap.{length:g}s')

    actions = [bad_imu, bad_reference, parameter, service, imu_gap]
    dead = None
    try:
        deadline = time.monotonic() + startup_timeout
        while not first and time.monotonic() < deadline and ctrl_proc.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        if not first:
            raise RuntimeError(f'the controller process sent no torque in {startup_timeout:g} s '
                               f'(exit code {ctrl_proc.poll()})')
        floor_proc = _floor_process(seconds, domain)
        start = time.monotonic()
        last_event[0] = start
        end = start + seconds
        next_action = start + 2.0
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.005)
            if ctrl_proc.poll() is not None:
                raise RuntimeError(f'the controller process exited with {ctrl_proc.returncode}')
            if plant.physics_error is not None:  # its thread's step raised (a dead plant)
                raise RuntimeError(f'quad_plant_sim: {plant.physics_error}')
            if time.monotonic() >= next_action:
                rng.choice(actions)()
                next_action = time.monotonic() + rng.uniform(0.1, 2.5)
                if time.monotonic() < gap['until']:
                    last_event[0] = max(last_event[0], gap['until'])
        final = time.monotonic() + 1.2  # one more /diagnostics, covering the last second
        status.clear()
        while time.monotonic() < final or not status:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > final + 3.0:
                break
    except Exception as exc:  # noqa: B902 - a callback raised, or the controller died
        dead = f'{type(exc).__name__}: {exc}'
    finally:
        exit_code = _interrupt(ctrl_proc)
        log.seek(0)
        output = log.read()
        log.close()
        floor = _floor(floor_proc)
        loop = plant._physics  # the plant's physics thread: did the harness starve it?
        physics = {'step_max_ms': round(1e3 * getattr(loop, 'longest_step', 0.0), 3),
                   'wake_late_max_ms': round(1e3 * getattr(loop, 'latest_wake', 0.0), 3),
                   'rebased': getattr(loop, 'rebased', 0)}
        for n in nodes:
            executor.remove_node(n)
            n.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)
    if dead is None and (exit_code != 0 or 'FATAL' in output or 'Traceback' in output):
        dead = f'the controller exited with {exit_code} on SIGINT:\n{output[-2000:]}'
    stats.update({'seconds': seconds, 'seed': seed, 'airframe': airframe,
                  'dead_nodes': 0 if dead is None else 1, 'dead': dead,
                  'controller_exit_code': exit_code,
                  'plant_command_timeouts': plant.command_timeouts, 'plant_physics': physics,
                  **_controller_status(status), 'machine_floor': floor})
    stats['violations'] = stats['torque_violations'] + stats['error_violations']
    return stats


def _interrupt(proc, timeout=20.0):
    """SIGINT ``proc`` as Ctrl-C would; return its exit code (killed after ``timeout``)."""
    import signal

    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return None
