"""
Build ``third_party/tf2_msgs`` into the venv when the venv has no ``tf2_msgs``.

The PyPI ROS 2 wheels carry no tf2_msgs, and ``quad_plant_sim`` broadcasts its
attitude on /tf. This configures, builds and installs the one message with the
venv's cmake (pinned in requirements.txt), the system's C/C++ compiler and the
rosidl generators from the wheels. On a ROS install, where ``import tf2_msgs``
works, it does nothing. Usage: ``.venv/bin/python tools/build_tf2_msgs.py``.
"""

import os
import shutil
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    """Build and install tf2_msgs into ``sys.prefix`` unless it imports already."""
    if subprocess.run([sys.executable, '-c', 'import tf2_msgs.msg'],
                      capture_output=True).returncode == 0:
        print('tf2_msgs: already importable, nothing to build')
        return 0
    prefix = sys.prefix
    cmake = shutil.which('cmake', path=os.path.join(prefix, 'bin')) or shutil.which('cmake')
    if cmake is None:
        sys.exit('tf2_msgs: no cmake (requirements.txt pins the cmake wheel; pip install -r it)')
    env = dict(os.environ, AMENT_PREFIX_PATH=prefix, CMAKE_PREFIX_PATH=prefix,
               PATH=os.path.join(prefix, 'bin') + os.pathsep + os.environ.get('PATH', ''))
    build = tempfile.mkdtemp(prefix='tf2_msgs_build_')
    steps = ([cmake, '-S', os.path.join(ROOT, 'third_party', 'tf2_msgs'), '-B', build,
              f'-DCMAKE_INSTALL_PREFIX={prefix}', f'-DPython3_EXECUTABLE={sys.executable}',
              '-DCMAKE_BUILD_TYPE=Release', '-DBUILD_TESTING=OFF'],
             [cmake, '--build', build, '--parallel', str(os.cpu_count() or 2)],
             [cmake, '--install', build])
    try:
        for cmd in steps:
            done = subprocess.run(cmd, env=env, capture_output=True, text=True)
            if done.returncode:
                sys.stderr.write(done.stdout[-4000:] + done.stderr[-4000:])
                sys.exit(f'tf2_msgs: {" ".join(cmd[:2])} failed (exit {done.returncode})')
    finally:
        shutil.rmtree(build, ignore_errors=True)
    check = subprocess.run([sys.executable, '-c', 'from tf2_msgs.msg import TFMessage'],
                           env=env, capture_output=True, text=True)
    if check.returncode:
        sys.exit(f'tf2_msgs: built, but does not import: {check.stderr.strip()[-500:]}')
    print(f'tf2_msgs: built and installed into {prefix}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
