"""Two vehicles in namespaces uav1 and uav2 on one domain fly independently."""

import os

import numpy as np
import pytest
from geometry_msgs.msg import Vector3Stamped
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from dtdo_attitude.ros import messages as m
from dtdo_attitude.ros.controller_node import ControllerNode
from dtdo_attitude.ros.plant_node import PlantNode
from dtdo_attitude.ros.reference_node import ReferenceNode


def test_two_namespaced_vehicles_do_not_cross_talk(ros):
    targets = {'uav1': [0.2, -0.1, 0.0], 'uav2': [-0.3, 0.15, 0.1]}
    plants = {}
    for ns, target in targets.items():
        plants[ns] = ros.add(PlantNode(context=ros.context, namespace=ns, parameter_overrides=[
            Parameter('fault.time_constant', value=0.0),
            Parameter('fault.magnitude', value=[1.0, 1.0, 1.0])]))
        ros.add(ControllerNode(context=ros.context, namespace=ns))
        ros.add(ReferenceNode(context=ros.context, namespace=ns, parameter_overrides=[
            Parameter('reference.type', value='hold'),
            Parameter('reference.amplitude', value=target)]))
    probe = ros.node('probe')
    est = {ns: [] for ns in targets}
    for ns in targets:
        probe.create_subscription(Vector3Stamped, f'/{ns}/dtdo_controller/disturbance_estimate',
                                  lambda msg, ns=ns: est[ns].append(m.vector3_values(msg)), 100)

    def at_targets():  # the attitudes held and both observers' start-up transients over
        return all(np.allclose(plants[ns].plant.state.attitude, target, atol=2e-3) and
                   len(est[ns]) >= 20 and np.max(np.abs(est[ns][-20:])) < 0.02
                   for ns, target in targets.items())
    assert ros.spin(30.0, until=at_targets)
    for ns, target in targets.items():
        assert np.allclose(plants[ns].plant.state.attitude, target, atol=2e-3), ns
    client = probe.create_client(Trigger, '/uav1/quad_plant_sim/inject_fault')
    assert ros.call(client, Trigger.Request()).success
    n1, n2 = len(est['uav1']), len(est['uav2'])
    assert ros.spin(30.0, until=lambda: len(est['uav1']) >= n1 + 150 and  # 1.5 s at 100 Hz
                    len(est['uav2']) >= n2 + 150)
    uav1 = np.array(est['uav1'][n1 + 50:])
    uav2 = np.array(est['uav2'][n2:])
    # The fault, seen by uav1's observer only. A tick late by a fraction of a period (six nodes
    # in one process beside a busy core) spikes one estimate now and then: nearly all hold.
    inside = np.all(np.abs(uav1 - 1.0) <= 0.05, axis=1)
    assert len(uav1) > 50 and inside.mean() > 0.97, uav1[~inside]
    assert np.allclose(np.median(uav1, axis=0), 1.0, atol=0.01)
    assert np.max(np.abs(uav2)) < 0.1  # cross-talk would put uav1's 1.0 fault here
    assert type(plants['uav2'].plant.fault).__name__ == 'NoFault'
    for ns, target in targets.items():
        assert np.allclose(plants[ns].plant.state.attitude, target, atol=2e-3), ns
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
