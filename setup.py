"""Build script of the dtdo_attitude ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'dtdo_attitude'

setup(
    name=package_name,
    version='0.5.0',
    packages=find_packages(exclude=['test']),
    package_data={'dtdo_attitude.bench': ['tuned_gains.json']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/scenarios', glob('config/scenarios/*.yaml')),
        ('share/' + package_name + '/config/airframes', glob('config/airframes/*.yaml')),
        ('share/' + package_name + '/config/px4', glob('config/px4/*')),
        ('share/' + package_name, ['LICENSE', 'CHANGELOG.rst']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='dtdo_attitude developers',
    maintainer_email='dtdo-attitude@users.noreply.github.com',
    description='DTDO + discrete backstepping quadrotor attitude control for ROS 2 Jazzy',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'dtdo = dtdo_attitude.cli:main',
            'controller = dtdo_attitude.ros.entry:controller',
            'quad_plant_sim = dtdo_attitude.ros.entry:quad_plant_sim',
            'reference = dtdo_attitude.ros.entry:reference',
            'recorder = dtdo_attitude.ros.entry:recorder',
            'px4_bridge = dtdo_attitude.ros.entry:px4_bridge',
            'demo = dtdo_attitude.ros.demo:main',
        ],
    },
)
