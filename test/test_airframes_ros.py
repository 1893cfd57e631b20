"""
Each airframe file flies through the ROS nodes (real DDS, in process), fault and all.

The controller and ``quad_plant_sim`` both read ``config/airframes/<name>.yaml``
through ``--params-file`` (nothing else configures the vehicle); the reference
node flies the airframe scenario's waves; the plant's additive moment fault of
10% of each axis' authority rises from 5 s of plant time. The loop runs on
simulation time in lockstep (the plant publishes /clock and waits for each
period's command), so every period is flown whatever the machine's load: the
figures are the loop's, not the scheduler's. Errors are the plant's true attitude
against the reference at the truth's stamps. The real-time figures across
processes are ``dtdo bench airframes`` (README).
"""

import os

import numpy as np
import pytest
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.parameter import Parameter

from conftest import RosHarness
from dtdo_attitude.analysis.metrics import truth_error
from dtdo_attitude.ros import messages as m
from dtdo_attitude.ros.controller_node import ControllerNode
from dtdo_attitude.ros.demo import PAPER_CONTROLLER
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


SIM = [Parameter('use_sim_time', value=True)]


def _stamp(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


class TruthProbe:
    """The plant's true attitude (with its own time) and the reference, by their stamps."""

    def __init__(self, ros, plant):
        self.plant, self.node = plant, ros.node('probe')
        self.truth, self.refs = [], []
        self.node.create_subscription(Vector3Stamped, 'quad_plant_sim/attitude', lambda msg:
                                      self.truth.append((_stamp(msg), plant.plant.time,
                                                         *m.vector3_values(msg))), 100)
        self.node.create_subscription(Vector3Stamped, 'attitude_reference', lambda msg:
                                      self.refs.append((_stamp(msg), *m.vector3_values(msg))),
                                      100)

    def errors_after(self, plant_time):
        """Return the true tracking errors (n, 3) from ``plant_time`` of the plant's clock on."""
        tr, rf = np.array(self.truth), np.array(self.refs)
        t, error = truth_error(tr[:, 0], tr[:, 2:], rf[:, 0], rf[:, 1:])
        return error[np.interp(t, tr[:, 0], tr[:, 1]) >= plant_time]


def fly(airframe, plant_overrides=(), seconds=9.0):
    """Fly ``airframe``; return (true tracking errors (n, 3) 1 s after the fault on, the plant)."""
    path = os.path.join(ROOT, 'config', 'airframes', f'{airframe}.yaml')
    ros = RosHarness(args=['--ros-args', '--params-file', path])
    try:
        plant = ros.add(PlantNode(context=ros.context, parameter_overrides=FAULT + [
            Parameter('publish_clock', value=True)] + list(plant_overrides)))
        ctrl = ros.add(ControllerNode(context=ros.context, parameter_overrides=SIM))
        ros.add(ReferenceNode(context=ros.context, parameter_overrides=WAVE + SIM))
        probe = TruthProbe(ros, plant)
        ros.spin(120.0, until=lambda: plant.plant.time > seconds)
        assert plant.plant.time > seconds, 'the plant did not run'
        assert plant.lockstep.timeouts <= 3 and ctrl.monitor.missed == 0  # every period
        return probe.errors_after(6.0), plant
    finally:
        ros.close()


@pytest.mark.parametrize('airframe', ['paper', 'hummingbird', 'px4_sih', 'crazyflie'])
def test_each_airframe_flies_through_ros_with_the_fault(airframe):
    e, plant = fly(airframe)
    rms = np.sqrt(np.mean(e * e, axis=0))
    assert len(e) > 250 and np.all(np.isfinite(e))   # 3 s of plant time, every period
    assert np.all(rms[:2] <= 1e-3) and rms[2] <= 2e-3, rms
    assert plant.scenario.plant == ('continuous' if airframe == 'paper' else 'rigid_body')


def test_crazyflie_with_the_model_lag_half_and_twice_the_motors():
    # In real time, late ticks on a loaded machine cost periods of model mismatch (fresh-clone
    # CI runs measured 1.9e-3 and 2.3e-3 rad roll with the motors 2x slower); in lockstep every
    # period is flown, so the goal holds: stable and within 3x the matched figure.
    matched, _ = fly('crazyflie')
    base = np.sqrt(np.mean(matched * matched, axis=0))
    for scale in (0.5, 2.0):   # true motor time constant / the model's
        e, _ = fly('crazyflie', [Parameter('rotor.time_constant_scale', value=scale)])
        rms = np.sqrt(np.mean(e * e, axis=0))
        assert np.all(np.isfinite(e)) and np.all(rms <= 3.0 * base + 1e-5), (scale, rms, base)


@pytest.mark.parametrize('gap', [0.2, 1.0, 1.5, 2.0, 2.5])
def test_an_imu_gap_in_the_paper_scenario_through_the_topics_does_not_lose_the_vehicle(gap):
    # `make demo`'s nodes (quad_plant_sim's paper model, the demo's controller, the erf
    # reference) in lockstep, the paper's fault on from 3 s; the plant keeps flying while its
    # Imu goes quiet from 5 s for `gap` s. Measured with the recovery engaged on the paper's
    # Euler-angle plant: a 0.2 s gap lost (angles past 3 rad, rates past 500 rad/s). A gap's
    # zero torque leaves the yaw spinning (the fault's 125 rad/s^2) and the pitch anywhere;
    # after 1.5 and 2.5 s the Euler solution nearest the model's prediction was the wrong one,
    # and these flights were lost until the loop asked the model which one fits
    # (live/branch.py).
    ros = RosHarness()
    try:
        plant = ros.add(PlantNode(context=ros.context, parameter_overrides=[
            Parameter('fault.onset_time', value=3.0), Parameter('publish_clock', value=True)]))
        publish = plant._publish_imu

        def gated(*sample):
            if not 5.0 <= plant.plant.time < 5.0 + gap:
                publish(*sample)

        plant._publish_imu = gated
        ctrl = ros.add(ControllerNode(context=ros.context,
                                      parameter_overrides=SIM + PAPER_CONTROLLER))
        ros.add(ReferenceNode(context=ros.context, parameter_overrides=SIM))
        probe, torques = TruthProbe(ros, plant), []
        probe.node.create_subscription(WrenchStamped, 'torque_command', lambda msg:
                                       torques.append(m.wrench_torque(msg)), 100)
        end = 5.0 + gap + 2.5
        ros.spin(120.0, until=lambda: plant.plant.time > end or plant.diverged)
        assert plant.plant.time > end and not plant.diverged
        late = probe.errors_after(5.0 + gap + 1.0)
        rms = np.sqrt(np.mean(late * late, axis=0))
        assert len(late) > 100 and np.all(np.isfinite(late)) and np.all(np.isfinite(torques))
        assert np.all(rms < 1e-3) and np.max(np.abs(late)) < 5e-3, rms
        assert ctrl.loop.recovery.engagements == 0
    finally:
        ros.close()
