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


RESULTS = {  # README row -> the scenario overrides that produce it
    'paper Euler plant, `euler`, DTDO': {},
    'same, without DTDO (`--no-observer`)': {'use_observer': False},
    'continuous plant, `zoh`, a1 = zeta = -0.7, DTDO': {
        'plant': 'continuous', 'discretization': 'zoh', 'a1': -0.7, 'zeta': -0.7},
}


def _results_rows():
    text = open(os.path.join(ROOT, 'README.md'), encoding='utf-8').read()
    section = text.split('## Results', 1)[1].split('\n## ', 1)[0]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if len(cells) == 4 and cells[0] in RESULTS:
            rows[cells[0]] = [float(c) for c in cells[1:]]
    return rows


def test_the_readme_results_are_what_the_simulator_computes():
    from dtdo_attitude.params import scenario as sc
    from dtdo_attitude.sim.simulate import simulate

    rows = _results_rows()
    assert set(rows) == set(RESULTS)
    for name, overrides in RESULTS.items():
        got = simulate(sc.load('paper', overrides)).metrics().rms_error_post_fault
        # the README shows three significant digits
        assert got == pytest.approx(rows[name], rel=5e-3), (name, got)


def test_the_readme_is_for_users():
    text = open(os.path.join(ROOT, 'README.md'), encoding='utf-8').read()
    assert max(len(line) for line in text.splitlines()) <= 400
    assert not re.search(r'(^|[^0-9A-Za-z_/.-])[0-9a-f]{7,12}([^0-9A-Za-z_]|$)', text)
    first = [line for line in text.splitlines()[1:] if line.strip()][0]
    assert 'attitude control' in first  # what it is, first
