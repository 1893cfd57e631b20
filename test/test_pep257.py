"""ament_pep257 on the package (the standard ament_python lint test), in a fresh interpreter."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CODE = ('import sys\n'
        'from ament_pep257.main import main\n'
        'sys.exit(main(argv=[".", "test"]))\n')


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    r = subprocess.run([sys.executable, '-c', CODE], capture_output=True, text=True, cwd=ROOT,
                       timeout=600)
    assert r.returncode == 0, 'code style errors / warnings:\n' + r.stdout + r.stderr
