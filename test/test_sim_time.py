"""With ``use_sim_time`` the controller's loop follows /clock, faster than real time."""

import time

from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu

from dtdo_attitude.ros import messages as m
from dtdo_attitude.ros.controller_node import ControllerNode


def test_the_controller_ticks_on_the_ros_clock_with_use_sim_time(ros):
    ctrl = ros.add(ControllerNode(context=ros.context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('use_observer', value=False)]))
    node = ros.node('sim')
    pub_clock = node.create_publisher(ClockMsg, '/clock', QoSProfile(depth=10))
    pub_imu = node.create_publisher(Imu, 'imu', m.SENSOR_QOS)
    pub_ref = node.create_publisher(Vector3Stamped, 'attitude_reference', m.RELIABLE_QOS)
    torques = []
    node.create_subscription(WrenchStamped, 'torque_command',
                             lambda msg: torques.append(m.stamp_nanoseconds(msg.header.stamp)),
                             100)
    t_ns = 1_000_000_000                      # a simulator's clock, 1 s after its start
    step = 1_000_000                          # 1 ms of sim time per step
    wall = time.monotonic()
    while t_ns < 3_000_000_000:
        msg = ClockMsg()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 10 ** 9)
        pub_clock.publish(msg)
        imu = m.euler_imu_message(msg.clock, (0.02, 0.0, 0.0), (0.0, 0.0, 0.0))
        pub_imu.publish(imu)
        if t_ns % 10_000_000 == 0:
            pub_ref.publish(m.vector3_stamped(msg.clock, (0.0, 0.0, 0.0)))
        ros.spin(0.0002)
        t_ns += step
    ros.spin(0.05)
    elapsed = time.monotonic() - wall
    flying = [t for t in torques if t >= 1_500_000_000]
    # Stamped on the simulator's clock, one per 10 ms of it, though the wall ran faster or slower.
    assert torques and max(torques) <= 3_000_000_000 and min(torques) >= 1_000_000_000
    assert 130 <= len(flying) <= 151, (len(flying), elapsed)
    # Only the first samples, before the controller's clock has heard /clock, can be refused.
    refused = sum(ctrl.loop.gate.dropped.get(k, 0) for k in ('stamp_too_old', 'stamp_in_future'))
    assert ctrl.loop.faults <= 1 and refused <= 3


def test_plant_and_controller_in_lockstep_on_sim_time(ros):
    from dtdo_attitude.ros.plant_node import PlantNode
    from dtdo_attitude.ros.reference_node import ReferenceNode

    sim = [Parameter('use_sim_time', value=True)]
    plant = ros.add(PlantNode(context=ros.context, parameter_overrides=[
        Parameter('publish_clock', value=True), Parameter('fault.onset_time', value=2.0)]))
    ctrl = ros.add(ControllerNode(context=ros.context, parameter_overrides=sim))
    ros.add(ReferenceNode(context=ros.context, parameter_overrides=sim + [
        Parameter('reference.type', value='hold'),
        Parameter('reference.amplitude', value=[0.1, -0.1, 0.05])]))
    errors = []
    ros.node('probe').create_subscription(
        Vector3Stamped, 'dtdo_controller/tracking_error',
        lambda msg: errors.append((m.stamp_nanoseconds(msg.header.stamp),
                                   m.vector3_values(msg))), 100)
    wall = time.monotonic()
    start_ns = plant.lockstep.sim_ns
    assert ros.spin(60.0, until=lambda: plant.lockstep.sim_ns - start_ns >= 5_000_000_000)
    elapsed = time.monotonic() - wall
    post = [e for t, e in errors if t - start_ns >= 3_000_000_000]
    import numpy as np
    rms = np.sqrt(np.mean(np.square(post), axis=0))
    # The designed 4 Hz Q-filter (gains: auto) leaves the fault's 1 s ramp ~1.5 mrad RMS on
    # yaw (0.4 on roll and pitch); the unfiltered observer's 0.2 came with a radius > 1 at
    # 0.6 T0 of unmodelled delay.
    assert len(post) >= 190 and np.all(rms <= 2e-3), rms          # every period flown
    assert plant.lockstep.timeouts <= 3                              # only while starting
    assert ctrl.monitor.missed == 0
    print(f'lockstep: 5 s of sim time in {elapsed:.2f} s wall')
