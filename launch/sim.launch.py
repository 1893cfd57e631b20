"""
Start plant, controller, reference and recorder with the shipped config files.

    ros2 launch dtdo_attitude sim.launch.py namespace:=uav1 record:=true airframe:=crazyflie

``airframe`` names a file of ``config/airframes`` that configures both the
controller and the plant (default ``paper``).

Needs a full ROS 2 install (launch, launch_ros); the same four nodes run in one
process with ``ros2 run dtdo_attitude demo``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node


def generate_launch_description():
    """Return the launch description."""
    config = os.path.join(get_package_share_directory('dtdo_attitude'), 'config')
    namespace = LaunchConfiguration('namespace')

    airframe = PathJoinSubstitution([config, 'airframes',
                                     [LaunchConfiguration('airframe'), '.yaml']])

    def node(executable, name, config_file, vehicle=False):
        files = [os.path.join(config, config_file)] + ([airframe] if vehicle else [])
        return Node(package='dtdo_attitude', executable=executable, name=name,
                    namespace=namespace, output='screen', parameters=files)

    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='',
                              description='vehicle namespace, e.g. uav1'),
        DeclareLaunchArgument('record', default_value='true',
                              description='record every contract topic to MCAP'),
        DeclareLaunchArgument('airframe', default_value='paper',
                              description='config/airframes/<airframe>.yaml for both '
                                          'controller and plant'),
        node('quad_plant_sim', 'quad_plant_sim', 'quad_plant_sim.yaml', vehicle=True),
        node('controller', 'dtdo_controller', 'controller.yaml', vehicle=True),
        node('reference', 'attitude_reference', 'reference.yaml'),
        Node(package='dtdo_attitude', executable='recorder', name='mcap_recorder',
             namespace=namespace, output='screen',
             parameters=[os.path.join(config, 'recorder.yaml')],
             condition=IfCondition(LaunchConfiguration('record'))),
    ])
