"""The shipped config files load as ROS parameter files and equal the code's defaults."""

import os

import pytest
import yaml

from dtdo_attitude.params.table import flatten
from dtdo_attitude.params.nodes import node_defaults

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _file_values(stem):
    with open(os.path.join(ROOT, 'config', f'{stem}.yaml'), encoding='utf-8') as fh:
        tree = yaml.safe_load(fh)
    return flatten(tree['/**']['ros__parameters'])


@pytest.mark.parametrize('stem', ['controller', 'quad_plant_sim', 'reference', 'recorder'])
def test_config_file_equals_declared_defaults(stem):
    expected = {k: list(v) if isinstance(v, tuple) else v
                for k, v in node_defaults()[stem].items()}
    assert _file_values(stem) == expected


def test_paper_scenario_file_holds_exactly_the_table_defaults():
    from dtdo_attitude.params.scenario import load_values
    from dtdo_attitude.params.table import ALL_PARAMETERS

    values = load_values('paper')
    differ = {k: v for k, v in values.items()
              if ALL_PARAMETERS[k].coerce(v) != ALL_PARAMETERS[k].default}
    assert differ == {} and len(values) >= 20


def test_the_readme_names_the_node_gains_mode_and_its_box():
    from dtdo_attitude.analysis.design import LIMIT, Box
    from dtdo_attitude.params.nodes import CONTROLLER_NODE_DEFAULTS

    text = open(os.path.join(ROOT, 'README.md'), encoding='utf-8').read()
    assert CONTROLLER_NODE_DEFAULTS['gains'] == 'auto' and '(`gains: auto`, the node' in text
    box = Box()
    assert f'below {LIMIT:g} on every plant' in text
    assert f'delay {box.delay[0]:g} to {box.delay[1]:g} T0' in text
    assert f'lag x{box.lag_ratio[0]:g} or x{box.lag_ratio[1]:g}' in text
    assert (f'inertia x{box.inertia_ratio[0]:g} or x{box.inertia_ratio[1]:g}') in text


@pytest.mark.parametrize('mode', ['manual', 'auto'])
def test_controller_yaml_loads_through_rclpy_params_file(mode, capfd):
    import rclpy
    from rclpy.context import Context

    from dtdo_attitude.ros.controller_node import ControllerNode

    path = os.path.join(ROOT, 'config', 'controller.yaml')
    ctx = Context()
    rclpy.init(context=ctx, domain_id=231,
               args=['--ros-args', '--params-file', path, '-p', 'a1:=[-0.6, -0.6, -0.6]',
                     '-p', f'gains:={mode}'])
    try:
        node = ControllerNode(context=ctx, parameter_overrides=[])
        assert list(node.get_parameter('zeta').value) == [-0.7, -0.7, -0.7]
        assert list(node.get_parameter('a1').value) == [-0.6, -0.6, -0.6]
        flown = node.loop.controller.gains.a1
        if mode == 'manual':
            assert flown == (-0.6, -0.6, -0.6)  # exact: the typed parameter, not computed
        else:  # the design flies, and the log says the typed a1 does not
            assert flown != pytest.approx((-0.6, -0.6, -0.6), abs=1e-6)
            assert 'a1 set but gains is auto' in capfd.readouterr().err
        assert node.get_parameter('discretization').value == 'zoh'
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_launch_file_names_the_contract_nodes():
    text = open(os.path.join(ROOT, 'launch', 'sim.launch.py'), encoding='utf-8').read()
    for exe, name in [('quad_plant_sim', 'quad_plant_sim'), ('controller', 'dtdo_controller'),
                      ('reference', 'attitude_reference'), ('recorder', 'mcap_recorder')]:
        assert f"'{exe}'" in text and f"'{name}'" in text
    compile(text, 'sim.launch.py', 'exec')


def test_the_sih_file_layers_the_motor_lag_as_flown_and_its_poles_on_the_other_two():
    """``... offboard.yaml --params-file px4/sih.yaml``: SIH's lag through PX4, and its poles."""
    import rclpy
    from rclpy.context import Context

    from dtdo_attitude.params.nodes import PX4_SIH_FILES
    from dtdo_attitude.ros.controller_node import ControllerNode

    files = [os.path.join(ROOT, f) for f in PX4_SIH_FILES]
    with open(files[2], encoding='utf-8') as fh:
        layer = flatten(yaml.safe_load(fh)['/**']['ros__parameters'])
    assert set(layer) == {'model.motor_time_constant', 'a1', 'zeta'}
    ctx = Context()
    rclpy.init(context=ctx, domain_id=230,
               args=['--ros-args'] + [a for f in files for a in ('--params-file', f)])
    try:
        node = ControllerNode(context=ctx, parameter_overrides=[])
        flown = node.loop.controller
        assert flown.model.motor_time_constant == pytest.approx(0.125, abs=1e-12)
        assert flown.gains.a1 == tuple(layer['a1']) and flown.gains.zeta == tuple(layer['zeta'])
        assert flown.model.input_delay == pytest.approx(0.03, abs=1e-12)  # offboard.yaml's
        assert flown.model.ixx == 0.025                                   # the airframe's
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_the_px4_offboard_file_layers_its_overrides_on_the_airframe_file():
    """``--params-file px4_sih.yaml --params-file px4/offboard.yaml``: physics, then overrides."""
    import rclpy
    from rclpy.context import Context

    from dtdo_attitude.params.scenario import load
    from dtdo_attitude.ros.controller_node import ControllerNode

    files = [os.path.join(ROOT, 'config', 'airframes', 'px4_sih.yaml'),
             os.path.join(ROOT, 'config', 'px4', 'offboard.yaml')]
    with open(files[1], encoding='utf-8') as fh:
        layer = flatten(yaml.safe_load(fh)['/**']['ros__parameters'])
    assert set(layer) == {'sample_period', 'model.input_delay', 'state_timeout', 'gains', 'a1',
                          'zeta', 'lag_compensation', 'observer.bandwidth',
                          'command_limit', 'joint_limit'}   # no physics here
    designed = load('airframe', {}, 'px4_sih').gains.command_limit
    assert layer['command_limit'] == pytest.approx(list(designed), abs=1e-6)  # the design's
    ctx = Context()
    rclpy.init(context=ctx, domain_id=232,
               args=['--ros-args', '--params-file', files[0], '--params-file', files[1]])
    try:
        node = ControllerNode(context=ctx, parameter_overrides=[])
        assert node.get_parameter('model.ixx').value == 0.025   # the airframe's, unchanged
        flown = node.loop.controller
        assert flown.model.input_delay == pytest.approx(0.03, abs=1e-12)
        assert flown.model.sample_period == 0.004    # SIH's own step (the file says why)
        assert flown.gains.a1 == tuple(layer['a1']) and flown.gains.zeta == tuple(layer['zeta'])
        assert flown.gains.observer_bandwidth == 6.0
        assert flown.model.rotors is None   # PX4's allocator mixes (the file says why)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def _node_core(args):
    import rclpy
    from rclpy.context import Context

    from dtdo_attitude.ros.controller_node import ControllerNode

    ctx = Context()
    rclpy.init(context=ctx, domain_id=232, args=['--ros-args', *args])
    try:
        node = ControllerNode(context=ctx, parameter_overrides=[])
        core = node.loop.controller.model, node.loop.controller.gains
        node.destroy_node()
        return core
    finally:
        rclpy.try_shutdown(context=ctx)


def _ros_value(v):
    return '[' + ', '.join(repr(float(x)) for x in v) + ']' if isinstance(v, list) else \
        (repr(float(v)) if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v))


@pytest.mark.parametrize('airframe', ['crazyflie', 'hummingbird', 'px4_sih'])
def test_an_airframes_physics_through_p_alone_flies_what_its_file_flies(airframe):
    # The "physics only ... through -p alone": every value of the file typed as
    # `-p NAME:=VALUE` gives the node the same model and the same gains: auto design, so the
    # figures `dtdo bench timing` takes through the file hold for it.
    path = os.path.join(ROOT, 'config', 'airframes', f'{airframe}.yaml')
    typed = [a for k, v in _file_values(f'airframes/{airframe}').items()
             for a in ('-p', f'{k}:={_ros_value(v)}')]
    by_file, by_p = _node_core(['--params-file', path]), _node_core(typed)
    assert by_p == by_file
    assert by_file[0].motor_time_constant > 0.0 and by_file[1].observer_bandwidth > 0.0
