"""Tests of the ``dtdo`` command line (exit codes, one-line errors, outputs)."""

import json
import os
import subprocess
import sys

import pytest

from dtdo_attitude.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_sim_prints_metrics_json(capsys):
    assert main(['sim', '--duration', '12', '--json', '-']) == 0
    d = json.loads(capsys.readouterr().out)
    assert d['scenario'] == 'paper' and d['plant'] == 'euler' and d['observer'] is True
    assert max(d['rms_error_post_fault'][:2]) <= 2e-5


def test_sim_with_out_writes_figures_and_comparison(tmp_path):
    out = tmp_path / 'run'
    assert main(['sim', '--duration', '13', '--out', str(out), '--json', '']) == 0
    names = set(os.listdir(out))
    assert {'attitude.png', 'tracking_error.png', 'disturbance_estimate.png', 'commands.png',
            'metrics.json', 'metrics_no_observer.json'} <= names
    assert (out / 'attitude.png').stat().st_size > 10_000
    with_obs = json.loads((out / 'metrics.json').read_text())
    without = json.loads((out / 'metrics_no_observer.json').read_text())
    assert without['rms_error_post_fault'][0] > 20 * with_obs['rms_error_post_fault'][0]


def test_divergence_is_one_line_and_exit_code_3(capsys):
    code = main(['sim', '--plant', 'continuous', '--json', '-'])
    cap = capsys.readouterr()
    assert code == 3
    assert json.loads(cap.out)['diverged'] is True
    assert cap.err.strip().count('\n') == 0 and 'diverged at t =' in cap.err
    assert 'nan' not in cap.out.lower()


@pytest.mark.parametrize('argv,match', [
    (['sim', '--set', 'a1=1.0'], r'a1: expected 3 values in \(-1, 1\)'),
    (['sim', '--set', 'zeta=[0.2, 0.2]'], 'zeta: expected 3 values'),
    (['sim', '--set', 'bogus.key=1'], "unknown parameter 'bogus.key'"),
    (['sim', '--set', 'model.ixx=0'], 'model.ixx'),
    (['sim', '--set', 'sample_period=-1'], 'sample_period'),
    (['sim', '--set', 'initial.attitude=[nan, 0, 0]'], 'initial.attitude'),
    (['sim', '--set', 'noequals'], '--set: expected name=value'),
    (['stability', '--set', 'zeta=-1'], 'zeta'),
    (['sim', '--scenario', 'nope'], "no file or shipped scenario named 'nope'"),
    (['bench', 'px4'], 'bench px4: --px4 DIR is required'),
    (['bench', 'px4', '--px4', '/nonexistent'], '--px4: no /nonexistent/PX4-Autopilot/build'),
])
def test_bad_input_gets_one_clear_line_and_exit_2(capsys, argv, match):
    import re
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith('dtdo: error: ') and err.count('\n') == 1
    assert re.search(match, err), err
    assert 'Traceback' not in err


def test_stability_prints_radii_and_margin(capsys):
    assert main(['stability', '--discretization', 'zoh', '--set', 'a1=-0.7',
                 '--set', 'zeta=-0.7', '--json', '-']) == 0
    d = json.loads(capsys.readouterr().out)
    w = d['with_observer']
    assert w['spectral_radius_zoh_plant'] == pytest.approx(0.7, abs=1e-6)
    assert w['delay_margin_zoh_plant'] == pytest.approx(0.473, abs=0.01)
    assert main(['stability']) == 0
    assert '3.0057' in capsys.readouterr().out


def test_installed_console_script_runs():
    exe = os.path.join(os.path.dirname(sys.executable), 'dtdo')
    if not os.path.exists(exe):
        exe = None
    cmd = [exe] if exe else [sys.executable, '-m', 'dtdo_attitude.cli']
    r = subprocess.run(cmd + ['sim', '--duration', '0.5', '--json', '-'], capture_output=True,
                       text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)['duration'] == 0.5


def test_params_lists_every_name(capsys):
    from dtdo_attitude.params.table import ALL_PARAMETERS
    assert main(['params']) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in ALL_PARAMETERS)


def test_the_sitl_stand_in_docs_px4_md_prints_runs_as_printed(capsys):
    """The offline screen of the PX4 SITL loop flies the 100 Hz file near SITL's roll figure."""
    import re
    import shlex

    with open(os.path.join(ROOT, 'docs', 'px4.md'), encoding='utf-8') as fh:
        blocks = re.findall(r'```text\n(.*?)```', fh.read(), re.S)
    command = [b for b in blocks if 'rotor.time_constant_scale=2.4' in b]
    assert len(command) == 1
    argv = shlex.split(command[0].replace('\\\n', ' '))
    assert argv[0] == '.venv/bin/dtdo'
    assert main(argv[1:]) == 0
    d = json.loads(capsys.readouterr().out)
    # 0.0176 / 0.0155 / 0.045 rad measured; SITL flew this file at 0.017-0.026 in roll
    assert not d['diverged'] and 0.012 < d['rms_error_post_fault'][0] < 0.025
