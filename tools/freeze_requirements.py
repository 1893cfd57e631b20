"""
Regenerate requirements.txt from the venv: every distribution pinned.

The ROS wheels ship ``*.egg-info`` metadata stubs for the packages they carry
(``rclpy``, ``std_msgs``, ...); those are not PyPI distributions and are left
out, as are pip itself and this package.
"""

import glob
import os
import re
import subprocess
import sys

HEADER = """\
# Every pip dependency, pinned: ROS 2 Jazzy wheels, core numerics, bag I/O, tests, tooling.
# Regenerate with: .venv/bin/python tools/freeze_requirements.py
"""


def norm(name):
    """Return the normalized distribution name."""
    return re.sub(r'[-_.]+', '-', name).lower()


def main():
    """Write requirements.txt."""
    site = subprocess.check_output([sys.executable, '-c',
                                    'import sysconfig; print(sysconfig.get_paths()["purelib"])'],
                                   text=True).strip()
    stubs = {norm(os.path.basename(p).split('-')[0])
             for p in glob.glob(os.path.join(site, '*.egg-info'))}
    lines = subprocess.check_output([sys.executable, '-m', 'pip', 'freeze', '--all',
                                     '--exclude-editable'], text=True).splitlines()
    keep = [ln for ln in lines if '==' in ln
            and norm(ln.split('==')[0]) not in stubs | {'pip', 'dtdo-attitude'}]
    with open('requirements.txt', 'w', encoding='utf-8') as fh:
        fh.write(HEADER + '\n'.join(sorted(keep, key=str.lower)) + '\n')
    print(f'{len(keep)} pinned, {len(stubs)} ROS metadata stubs left out')


if __name__ == '__main__':
    main()
