"""
Each airframe file flies through the ROS nodes (real DDS, in process), fault and all.

The controller and ``quad_plant_sim`` both read ``config/airframes/<name>.yaml``
through ``--params-file`` (nothing else configures the vehicle); the reference
node flies the airframe scenario's waves; the plant's additive moment fault of
10% of each axis' authority rises from 5 s of plant time.
"""

import os

import numpy as np
import pytest
from geometry_msgs.msg import Vector3Stamped
from rclpy.parameter import Parameter

from conftest import RosHarness
from dtdo_attitude.ros import messages as m
from dtdo_attitude.ros.controller_node import ControllerNode
from dtdo_attitude.ros.plant_node import PlantNode
from dtdo_attitude.ros.reference_node import ReferenceNode

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WAVE = [Parameter('reference.type', value='wave'),
        Parameter('reference.amplitude', value=[0.2, 0.2, 0.5]),
        Parameter('reference.frequencies', value=[0.5, 0.35])]
FAULT = [Parameter('fault.type', value='additive'), Parameter('fault.relative', value=True),
         Parameter('fault.magnitude', value=[0.1, 0.1, 0.1]),
         Parameter('fault.onset_time', value=5.0), Parameter('fault.time_constant', value=0.2),
         Parameter('disturbance.enabled', value=False)]


def fly(airframe, plant_overrides=(), seconds=9.0):
    """Fly ``airframe``; return (tracking errors (n, 3) from 1 s after the fault, the plant)."""
    path = os.path.join(ROOT, 'config', 'airframes', f'{airframe}.yaml')
    ros = RosHarness(args=['--ros-args', '--params-file', path])
    try:
        plant = ros.add(PlantNode(context=ros.context, parameter_overrides=FAULT
                                  + list(plant_overrides)))
        ros.add(ControllerNode(context=ros.context))
        ros.add(ReferenceNode(context=ros.context, parameter_overrides=WAVE))
        probe = ros.node('probe')
        errors = []
        probe.create_subscription(Vector3Stamped, 'dtdo_controller/tracking_error',
                                  lambda msg: errors.append((plant.plant.time,
                                                             m.vector3_values(msg))), 100)
        ros.spin(seconds, until=lambda: plant.plant.time > seconds - 0.5)
        assert plant.plant.time > 6.5, 'the plant did not run'
        e = np.array([v for t, v in errors if t >= 6.0])
        return e, plant
    finally:
        ros.close()


@pytest.mark.parametrize('airframe', ['paper', 'hummingbird', 'px4_sih', 'crazyflie'])
def test_each_airframe_flies_through_ros_with_the_fault(airframe):
    e, plant = fly(airframe)
    rms = np.sqrt(np.mean(e * e, axis=0))
    assert len(e) > 100 and np.all(np.isfinite(e))
    # px4_sih flies the yaw turn at its rotor limit (about a thousand saturated periods): in
    # real time on a loaded machine it has measured 2.5e-4 and 1.06e-3 rad roll, so the goal
    # of 1e-3 is not met reliably (README); the test holds it to 3e-3.
    bound = 3e-3 if airframe == 'px4_sih' else 1e-3
    assert np.all(rms[:2] <= bound) and rms[2] <= 2e-3, rms
    assert plant.scenario.plant == ('continuous' if airframe == 'paper' else 'rigid_body')


def test_crazyflie_with_the_model_lag_half_and_twice_the_motors():
    # The 3x-of-matched comparison and the 1e-3 goal are checked offline, where they are
    # deterministic (test_airframes.py). Here, in real time, late ticks on a loaded machine
    # cost periods of model mismatch: with the motors 2x slower than the model, fresh-clone
    # CI runs measured 1.9e-3 and 2.3e-3 rad roll (other runs 2.2e-4), so this test holds the
    # loop to bounded and within 5e-3 (README: not reliably within the goal in real time).
    for scale in (0.5, 2.0):   # true motor time constant / the model's
        e, _ = fly('crazyflie', [Parameter('rotor.time_constant_scale', value=scale)])
        rms = np.sqrt(np.mean(e * e, axis=0))
        assert np.all(rms[:2] <= 5e-3) and rms[2] <= 2e-3, (scale, rms)
