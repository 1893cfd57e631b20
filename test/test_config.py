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


@pytest.mark.parametrize('stem', ['controller', 'quad_plant_sim', 'reference'])
def test_config_file_equals_declared_defaults(stem):
    expected = {k: list(v) if isinstance(v, tuple) else v
                for k, v in node_defaults()[stem].items()}
    assert _file_values(stem) == expected


def test_controller_yaml_loads_through_rclpy_params_file():
    import rclpy
    from rclpy.context import Context

    from dtdo_attitude.ros.controller_node import ControllerNode

    path = os.path.join(ROOT, 'config', 'controller.yaml')
    ctx = Context()
    rclpy.init(context=ctx, domain_id=231,
               args=['--ros-args', '--params-file', path, '-p', 'a1:=[-0.6, -0.6, -0.6]'])
    try:
        node = ControllerNode(context=ctx, parameter_overrides=[])
        assert list(node.get_parameter('zeta').value) == [-0.7, -0.7, -0.7]
        assert list(node.get_parameter('a1').value) == [-0.6, -0.6, -0.6]
        assert node.controller.gains.a1 == (-0.6, -0.6, -0.6)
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
