"""Two vehicles in namespaces uav1 and uav2 on one domain fly independently."""


import numpy as np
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
    ros.spin(2.5)
    for ns, target in targets.items():
        assert np.allclose(plants[ns].plant.state.attitude, target, atol=2e-3), ns
    client = probe.create_client(Trigger, '/uav1/quad_plant_sim/inject_fault')
    assert ros.call(client, Trigger.Request()).success
    n1, n2 = len(est['uav1']), len(est['uav2'])
    ros.spin(1.5)
    uav1 = np.array(est['uav1'][n1 + 50:])
    uav2 = np.array(est['uav2'][n2:])
    assert np.allclose(uav1, 1.0, atol=0.05)  # the fault, seen by uav1's observer only
    assert np.max(np.abs(uav2)) < 0.1  # cross-talk would put uav1's 1.0 fault here
    assert type(plants['uav2'].plant.fault).__name__ == 'NoFault'
    for ns, target in targets.items():
        assert np.allclose(plants[ns].plant.state.attitude, target, atol=2e-3), ns
    names = dict(probe.get_topic_names_and_types())
    assert '/uav1/imu' in names and '/uav2/torque_command' in names and '/imu' not in names
