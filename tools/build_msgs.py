"""
Build the message packages of ``third_party/`` into the venv where they do not import.

The PyPI ROS 2 wheels carry neither tf2_msgs (``quad_plant_sim`` broadcasts its
attitude on /tf) nor px4_msgs (``px4_bridge``: the messages of the PX4 version
flown, PX4-Autopilot main at 02e73e3b6f, whose hashes PX4's uXRCE-DDS client
checks). This configures, builds and installs each with the venv's cmake
(pinned in requirements.txt), the system's C/C++ compiler and the rosidl
generators from the wheels. On a ROS install, where ``import tf2_msgs`` (or
``px4_msgs``) works, it does nothing for that package.
Usage: ``.venv/bin/python tools/build_msgs.py [PACKAGE ...]``.
"""

import os
import shutil
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


PACKAGES = {'tf2_msgs': 'TFMessage', 'px4_msgs': 'VehicleTorqueSetpoint'}


def main(packages=None):
    """Build and install each package into ``sys.prefix`` unless it imports already."""
    for name in packages or PACKAGES:
        build_one(name, PACKAGES[name])
    return 0


def build_one(name, probe):
    """Build and install ``third_party/<name>`` unless ``<name>.msg.<probe>`` imports."""
    if subprocess.run([sys.executable, '-c', f'from {name}.msg import {probe}'],
                      capture_output=True).returncode == 0:
        print(f'{name}: already importable, nothing to build')
        return
    prefix = sys.prefix
    cmake = shutil.which('cmake', path=os.path.join(prefix, 'bin')) or shutil.which('cmake')
    if cmake is None:
        sys.exit(f'{name}: no cmake (requirements.txt pins the cmake wheel; pip install -r it)')
    env = dict(os.environ, AMENT_PREFIX_PATH=prefix, CMAKE_PREFIX_PATH=prefix,
               PATH=os.path.join(prefix, 'bin') + os.pathsep + os.environ.get('PATH', ''))
    build = tempfile.mkdtemp(prefix=f'{name}_build_')
    steps = ([cmake, '-S', os.path.join(ROOT, 'third_party', name), '-B', build,
              f'-DCMAKE_INSTALL_PREFIX={prefix}', f'-DPython3_EXECUTABLE={sys.executable}',
              '-DCMAKE_BUILD_TYPE=Release', '-DBUILD_TESTING=OFF'],
             [cmake, '--build', build, '--parallel', str(os.cpu_count() or 2)],
             [cmake, '--install', build])
    try:
        for cmd in steps:
            done = subprocess.run(cmd, env=env, capture_output=True, text=True)
            if done.returncode:
                sys.stderr.write(done.stdout[-4000:] + done.stderr[-4000:])
                sys.exit(f'{name}: {" ".join(cmd[:2])} failed (exit {done.returncode})')
    finally:
        shutil.rmtree(build, ignore_errors=True)
    check = subprocess.run([sys.executable, '-c', f'from {name}.msg import {probe}'],
                           env=env, capture_output=True, text=True)
    if check.returncode:
        sys.exit(f'{name}: built, but does not import: {check.stderr.strip()[-500:]}')
    print(f'{name}: built and installed into {prefix}')


if __name__ == '__main__':
    unknown = sorted(set(sys.argv[1:]) - set(PACKAGES))
    if unknown:
        sys.exit(f'build_msgs: unknown package {unknown[0]!r} (known: {", ".join(PACKAGES)})')
    sys.exit(main(sys.argv[1:] or None))
