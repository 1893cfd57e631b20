"""Bag replay as a regression test: the fixture's torques are reproduced exactly."""

import os

import pytest

from dtdo_attitude.cli import main
from dtdo_attitude.core.exceptions import BagError
from dtdo_attitude.bags.replay import replay

FIXTURE = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'fixtures', 'demo_bag')


def test_current_controller_reproduces_the_recorded_torques_to_1e9():
    r = replay(FIXTURE)
    assert r.ticks >= 240 and r.flying_ticks >= 240
    assert max(r.max_deviation) <= 1e-9


@pytest.mark.parametrize('change', [{'zeta': (-0.5, -0.5, -0.5)}, {'use_observer': False},
                                    {'model.izz': 0.041}])
def test_changing_a_gain_or_the_model_makes_replay_fail(change):
    r = replay(FIXTURE, change)
    assert max(r.max_deviation) > 1e-3
    assert not r.within(1e-9)


def test_cli_replay_exit_codes(capsys):
    assert main(['replay', FIXTURE]) == 0
    assert 'max |torque deviation| roll 0.000e+00' in capsys.readouterr().out
    assert main(['replay', FIXTURE, '--set', 'a1=-0.5']) == 1
    assert 'FAILED' in capsys.readouterr().err
    assert main(['replay', FIXTURE, '--set', 'a1=2']) == 2
    assert main(['replay', FIXTURE, '--set', 'fault.type=none']) == 2
    assert 'not a controller parameter' in capsys.readouterr().err


def test_replay_needs_the_loop_inputs(tmp_path):
    from test_analysis import _partial_bag
    path = _partial_bag(tmp_path, ['/dtdo_controller/tracking_error', '/imu'])
    with pytest.raises(BagError, match='replay needs'):
        replay(path)


def test_a_live_flight_with_predicted_ticks_replays_exactly(ros, tmp_path):
    # A tick with no new Imu sample flies the state its model predicts: replay must take the
    # same decisions from the recorded stamps and ages, or every tick after one differs.
    # Recorded live, over DDS, with such ticks made by freezing the Imu (the same sample, stamp
    # and all, again: refused as duplicates) for about a tick at a time.
    import numpy as np
    from rclpy.parameter import Parameter

    from conftest import Feeder
    from dtdo_attitude.bags.analyze import ANALYSIS_ROLES, load
    from dtdo_attitude.ros.controller_node import ControllerNode
    from dtdo_attitude.ros.recorder_node import RecorderNode

    bag = str(tmp_path / 'bag')
    rec = ros.add(RecorderNode(context=ros.context, parameter_overrides=[
        Parameter('output', value=bag)]))
    ctrl = ros.add(ControllerNode(context=ros.context))
    feed = Feeder(ros)
    assert ros.spin(15.0, until=lambda: ctrl.loop.gate.accepted >= 50 and feed.flying())
    for _ in range(10):
        feed.frozen = True
        ros.spin(0.015)
        feed.frozen = False
        ros.spin(0.08)
    rec.close()
    flags = load(bag, '', ANALYSIS_ROLES + ('imu', 'inputs')).series('inputs').values[:, 3]
    predicted = int(np.sum((flags[:-1] == 2) & (flags[1:] == 1)))
    assert predicted >= 3, flags.tolist()
    r = replay(bag)
    assert r.flying_ticks > 50 and max(r.max_deviation) <= 1e-9 and r.flag_mismatches == 0, r


def test_a_gain_set_on_a_gains_auto_bag_starts_from_the_design():
    # The bag flew gains: auto. Setting one gain to the value the design gave it changes
    # nothing: the others stay the design's, not the table's defaults.
    from dtdo_attitude.bags.analyze import load
    from dtdo_attitude.params.scenario import design_of

    values = load(FIXTURE).controller_values()
    assert values['gains'] == 'auto'
    designed = design_of(values).gains
    assert replay(FIXTURE, {'zeta': designed.zeta}).within(1e-9)
    assert not replay(FIXTURE, {'zeta': tuple(z + 0.1 for z in designed.zeta)}).within(1e-3)


def test_a_controller_that_declared_each_parameter_alone_still_takes_the_set_values():
    # The fixture's controller started after the recorder: each parameter came in an event
    # of its own, logged after the first tick. Read as changes, those declarations (gains:
    # auto among them) put the design back over a --set zeta, and the replay passed.
    from dtdo_attitude.bags.analyze import load, node_parameters

    events = node_parameters(load(FIXTURE).series('parameters'), '/dtdo_controller')
    assert len(events) > 40
    assert not replay(FIXTURE, {'zeta': (-0.5, -0.5, -0.5)}).within(1e-3)
