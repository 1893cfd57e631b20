"""
Start one simulated vehicle per namespace, each as ``sim.launch.py`` starts one.

    ros2 launch dtdo_attitude multi.launch.py vehicles:=uav1,uav2 airframe:=crazyflie

Every vehicle gets plant, controller, reference (and, with ``record:=true``, a
recorder whose bag is named after its namespace) under ``/<name>``, so topics,
parameters, services, frames (``<name>/base_link``) and /diagnostics entries
stay apart. ``vehicles`` is checked before anything starts: names must be
distinct ROS name tokens.

Needs a full ROS 2 install (launch, launch_ros).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription, OpaqueFunction
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration

from dtdo_attitude.params.nodes import vehicle_namespaces


def _vehicles(context):
    names = vehicle_namespaces(LaunchConfiguration('vehicles').perform(context))
    sim = os.path.join(get_package_share_directory('dtdo_attitude'), 'launch', 'sim.launch.py')
    return [IncludeLaunchDescription(
        PythonLaunchDescriptionSource(sim),
        launch_arguments={'namespace': name,
                          'airframe': LaunchConfiguration('airframe').perform(context),
                          'record': LaunchConfiguration('record').perform(context)}.items())
            for name in names]


def generate_launch_description():
    """Return the launch description."""
    return LaunchDescription([
        DeclareLaunchArgument('vehicles', default_value='uav1,uav2',
                              description='comma-separated vehicle namespaces'),
        DeclareLaunchArgument('airframe', default_value='paper',
                              description='config/airframes/<airframe>.yaml for every vehicle'),
        DeclareLaunchArgument('record', default_value='false',
                              description='one MCAP bag per vehicle'),
        OpaqueFunction(function=_vehicles),
    ])
