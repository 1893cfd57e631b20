"""
Every command the README shows in a ``sh`` block runs, as a user types it, and exits 0.

``make test`` is the command running this test and is not started again;
``make demo`` (30 s) runs as its documented short variant.
"""

import os
import re
import subprocess

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHORT = {'make demo': "make demo DEMO_ARGS='-p duration:=3.0 -p fault_time:=1.0 "
                      "-p figures:=false -p output_dir:=runs/readme_demo'"}


def _commands():
    text = open(os.path.join(ROOT, 'README.md'), encoding='utf-8').read()
    out = []
    for block in re.findall(r'```sh\n(.*?)```', text, flags=re.S):
        for line in block.replace('\\\n', ' ').splitlines():
            line = line.split('  #')[0].strip()
            if line and line != 'make test':
                out.append(SHORT.get(line, line))
    return out


def test_the_readme_shows_commands():
    commands = _commands()
    assert len(commands) >= 12 and any(c.startswith('make demo') for c in commands)
    assert all(c.startswith(('make ', '.venv/bin/')) for c in commands), commands


@pytest.mark.parametrize('command', _commands())
def test_readme_command_runs(command):
    env = dict(os.environ, MPLBACKEND='Agg')
    env.pop('MAKEFLAGS', None)
    env.pop('MAKELEVEL', None)
    r = subprocess.run(['bash', '-c', command], cwd=ROOT, capture_output=True, text=True,
                       timeout=600, env=env)
    assert r.returncode == 0, f'{command}\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}'
