"""
ament_flake8 on the package (the standard ament_python lint test).

flake8 checks files in a pool of forked workers. A fork of a process that has
already run rclpy (DDS threads holding locks) can hang in the child, and the
whole suite runs in one process, so the linter runs in a fresh interpreter.
"""

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CODE = ('import sys\n'
        'from ament_flake8.main import main_with_errors\n'
        'rc, errors = main_with_errors(argv=[])\n'
        'print("\\n".join(errors))\n'
        'sys.exit(rc)\n')


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    r = subprocess.run([sys.executable, '-c', CODE], capture_output=True, text=True, cwd=ROOT,
                       timeout=600)
    assert r.returncode == 0, 'code style errors / warnings:\n' + r.stdout + r.stderr
