"""Two vehicles in namespaces uav1 and uav2 on one domain fly independently."""

import os
import signal
import subprocess

import numpy as np
import pytest
from geometry_msgs.msg import Vector3Stamped
from std_srvs.srv import Trigger

from dtdo_attitude.ros import messages as m
from dtdo_attitude.ros.entry import NODE_COMMAND
from dtdo_attitude.ros.ros_bench import popen


def _start(exe, ns, env, *extra):
    return popen([*NODE_COMMAND, exe, '--ros-args', '-r', f'__ns:=/{ns}', *extra],
                 env=env, text=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def _vehicle(ns, target, env):
    """Start one vehicle's plant, controller and reference, each its own process, in ``ns``."""
    # The setpoint rises smoothly (erf, 84% at 2 s, 99.5% at 4 s), and each controller is
    # designed for the link six processes on two cores give (model.input_delay 10 ms): with
    # the 3 ms default, commands 15 ms late or more lost both vehicles in 4 of 7 runs here
    # (offline, bench.liveloop.fly: fine at 10 ms of transport, 0.3 rad off at 15, lost at 30).
    # Their state_timeout is 0.2 s: in a fresh-clone suite the Imu stamps reached 51-58 ms of
    # age now and then, each a zero-torque tick and an observer restart that dropped uav1's
    # fault estimate to zero (offline, the tick flies 60 ms of Imu latency within 3e-4 rad).
    # The Imu at 250 Hz, not 1 kHz: two 1 kHz streams through six processes starved them on
    # a slower pair of cores (the plant's input zeroed by its 50 ms dead-man, the Imu 200 ms
    # stale; 2 of 4 runs lost a vehicle, with the code before or after the change that met it).
    return [_start('quad_plant_sim', ns, env, '-p', 'fault.time_constant:=0.0',
                   '-p', 'fault.magnitude:=[1.0, 1.0, 1.0]', '-p', 'imu_rate:=250.0'),
            _start('controller', ns, env, '-p', 'model.input_delay:=0.01', '-p',
                   'state_timeout:=0.2', '-p', 'design.imu_rate:=250.0'),
            _start('reference', ns, env, '-p', 'reference.type:=erf',
                   '-p', 'reference.rate:=0.5', '-p', f'reference.amplitude:={target}')]


def test_two_namespaced_vehicles_do_not_cross_talk(ros):
    # One process per node, as `ros2 run` starts them: six nodes in one Python process
    # share one GIL, not a vehicle's stack. On failure, the nodes' last log lines say why.
    targets = {'uav1': [0.2, -0.1, 0.0], 'uav2': [-0.3, 0.15, 0.1]}
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros.domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    procs = [p for ns, target in targets.items() for p in _vehicle(ns, target, env)]
    failure = None
    try:
        _fly_and_fault(ros, targets)
    except AssertionError as exc:
        failure = exc
    finally:
        outs = []
        for p in procs:
            p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                outs.append(p.communicate(timeout=20)[0])
            except subprocess.TimeoutExpired:
                p.kill()
                outs.append(p.communicate()[0])
    if failure is not None:
        logs = '\n'.join(' '.join(p.args[len(NODE_COMMAND):len(NODE_COMMAND) + 4]) + ':\n' +
                         '\n'.join(out.splitlines()[-6:]) for p, out in zip(procs, outs))
        raise AssertionError(f'{failure}\n{logs}')
    for out in outs:
        assert 'Traceback' not in out, out


def _fly_and_fault(ros, targets):
    probe = ros.node('probe')
    est = {ns: [] for ns in targets}
    att = {ns: [] for ns in targets}
    truth = {ns: [] for ns in targets}
    for ns in targets:
        probe.create_subscription(Vector3Stamped, f'/{ns}/dtdo_controller/disturbance_estimate',
                                  lambda msg, ns=ns: est[ns].append(m.vector3_values(msg)), 100)
        probe.create_subscription(Vector3Stamped, f'/{ns}/quad_plant_sim/attitude',
                                  lambda msg, ns=ns: att[ns].append(m.vector3_values(msg)), 100)
        probe.create_subscription(Vector3Stamped, f'/{ns}/quad_plant_sim/true_disturbance',
                                  lambda msg, ns=ns: truth[ns].append(m.vector3_values(msg)),
                                  100)

    def held(ns):  # the plant's own attitude, over its last 0.2 s
        return len(att[ns]) >= 20 and np.allclose(att[ns][-20:], [targets[ns]] * 20, atol=2e-3)

    def at_targets():  # the attitudes held and both observers' start-up transients over
        return all(held(ns) and len(est[ns]) >= 20 and np.max(np.abs(est[ns][-20:])) < 0.02
                   for ns in targets)
    assert ros.spin(90.0, until=at_targets), {ns: att[ns][-1:] for ns in targets}
    client = probe.create_client(Trigger, '/uav1/quad_plant_sim/inject_fault')
    assert ros.call(client, Trigger.Request(), timeout=20.0).success
    n1, n2, t2 = len(est['uav1']), len(est['uav2']), len(truth['uav2'])
    start = max(0, n1 - 50)  # the probe may see the first faulted estimates before the reply

    def onset():  # the first estimate past half the fault on every axis
        seen = np.all(np.array(est['uav1'][start:] or [[0.0] * 3]) > 0.5, axis=1)
        return start + int(np.argmax(seen)) if seen.any() else None
    # 1.5 s at 100 Hz after the observer saw it: the time it took (a busy core delays the
    # processes, not the law) is not what this test is about.
    assert ros.spin(30.0, until=lambda: onset() is not None and
                    len(est['uav1']) >= onset() + 150 and len(est['uav2']) >= n2 + 150)
    uav1 = np.array(est['uav1'][onset() + 50:onset() + 150])
    uav2 = np.array(est['uav2'][n2:])
    # The fault, seen by uav1's observer only; a tick late by a fraction of a period spikes
    # one estimate now and then, and a controller stalled past the plant's command_timeout
    # (its input zeroed for a moment, unknown to the observer) moved 6 of 100 to 1.14-1.23
    # on a machine whose CPU was being stolen: nine in ten hold, the median is the fault.
    inside = np.all(np.abs(uav1 - 1.0) <= 0.05, axis=1)
    assert len(uav1) > 50 and inside.mean() > 0.9, uav1[~inside]
    assert np.allclose(np.median(uav1, axis=0), 1.0, atol=0.01)
    # Cross-talk would put uav1's 1.0 fault here, in every estimate. A late tick spikes one
    # estimate on uav2 as on uav1 (0.2 seen once in a fresh-clone run, both cores busy).
    quiet = np.all(np.abs(uav2) < 0.1, axis=1)
    assert quiet.mean() > 0.97 and np.all(np.abs(np.median(uav2, axis=0)) < 0.01), uav2[~quiet]
    assert np.max(np.abs(truth['uav2'][t2:])) < 0.01  # and uav2's plant has no fault
    assert all(held(ns) for ns in targets), {ns: att[ns][-1] for ns in targets}
    names = dict(probe.get_topic_names_and_types())
    assert '/uav1/imu' in names and '/uav2/torque_command' in names and '/imu' not in names


@pytest.mark.parametrize('text,names', [('uav1,uav2', ['uav1', 'uav2']),
                                        (' uav1 , uav_2 ', ['uav1', 'uav_2'])])
def test_vehicle_namespaces_of_the_multi_vehicle_launch(text, names):
    from dtdo_attitude.params.nodes import vehicle_namespaces

    assert vehicle_namespaces(text) == names


@pytest.mark.parametrize('text', ['', 'uav1,uav1', '1uav', 'uav-1', 'uav1,/uav2', ','])
def test_bad_vehicle_lists_are_refused_with_the_value(text):
    from dtdo_attitude.core.exceptions import ParameterError
    from dtdo_attitude.params.nodes import vehicle_namespaces

    with pytest.raises(ParameterError, match=r'vehicles: expected distinct ROS name tokens'):
        vehicle_namespaces(text)


def test_namespaced_recorders_write_one_bag_per_vehicle(ros, tmp_path, monkeypatch):
    from dtdo_attitude.ros.recorder_node import RecorderNode

    monkeypatch.chdir(tmp_path)
    a = ros.add(RecorderNode(context=ros.context, namespace='uav1'))
    b = ros.add(RecorderNode(context=ros.context, namespace='uav2'))
    assert a.writer.directory != b.writer.directory
    assert os.path.basename(a.writer.directory).startswith('dtdo_uav1_')
    a.close()
    b.close()
