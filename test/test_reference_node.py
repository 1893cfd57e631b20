"""In-process test of ``attitude_reference`` over real DDS."""

import math
import time

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from dtdo_attitude.ros import messages as m
from dtdo_attitude.ros.reference_node import ReferenceNode


def test_publishes_the_paper_erf_profile_at_100_hz_and_validates_changes(ros):
    node = ros.add(ReferenceNode(context=ros.context))
    start = time.monotonic()
    probe = ros.node('probe')
    got = []
    probe.create_subscription(Vector3Stamped, 'attitude_reference',
                              lambda msg: got.append((time.monotonic(), m.vector3_values(msg))),
                              m.RELIABLE_QOS)
    assert ros.spin(20.0, until=lambda: len(got) >= 150)  # 1.5 s of it
    rate = (len(got) - 1) / (got[-1][0] - got[0][0])
    assert 90 < rate < 110
    t, v = got[-1]
    expect = 2.0 * math.erf(0.3 * (t - start))
    # Taken at its arrival here: 0.55 rad/s of slope, so 0.03 rad is 55 ms of delivery (20 ms
    # was seen in a fresh-clone suite); each value at its own stamp is the next test's claim.
    assert v[1] == np.clip(v[1], expect - 0.03, expect + 0.01) and v[2] == 0.0
    client = probe.create_client(SetParameters, 'attitude_reference/set_parameters')
    bad = ros.call(client, SetParameters.Request(parameters=[ParameterMsg(
        name='reference.type', value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                    string_value='square'))])).results[0]
    assert not bad.successful and 'reference.type: expected one of' in bad.reason
    ok = ros.call(client, SetParameters.Request(parameters=[ParameterMsg(
        name='reference.type', value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                    string_value='hold'))])).results[0]
    assert ok.successful
    assert ros.spin(10.0, until=lambda: got[-1][1] == (1.5, 2.0, 0.0))
    assert got[-1][1] == (1.5, 2.0, 0.0) and type(node.reference).__name__ == 'HoldReference'


def test_every_sample_is_the_profile_at_its_own_stamp(ros):
    # The controller fits its preview through the stamps: a value sampled at another instant
    # than its stamp (two clocks read apart, a preemption between them) is a kink in the
    # reference, which the paper's near-deadbeat gains turned into a 10 rad/s kick.
    from dtdo_attitude.sim.references import make_reference

    node = ros.add(ReferenceNode(context=ros.context))
    probe = ros.node('probe')
    got = []
    probe.create_subscription(Vector3Stamped, 'attitude_reference', lambda msg: got.append(
        (m.stamp_nanoseconds(msg.header.stamp), m.vector3_values(msg))), m.RELIABLE_QOS)
    assert ros.spin(20.0, until=lambda: len(got) >= 50)
    profile = make_reference('erf', (1.5, 2.0, 0.0), 0.3)
    assert node.start_ns is not None and got[0][0] >= node.start_ns
    for stamp, values in got:  # exact: the same float operations on the same instant
        assert values == profile.sample((stamp - node.start_ns) * 1e-9)[0]
