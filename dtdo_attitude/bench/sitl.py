"""
The PX4 SITL flights on record: ``benchmarks/px4_sitl.json`` and its BENCHMARKS.md section.

CI has no PX4 SITL, so ``dtdo bench px4 --px4 DIR --save`` keeps each run's
figures (:func:`summary` of what :func:`~dtdo_attitude.ros.px4_sitl.run_px4_bench`
returns) in ``benchmarks/px4_sitl.json`` and re-renders BENCHMARKS.md; a test
re-renders the section from the file and compares, and checks the README's
table. Only runs of the shipped configuration (both of our files, no ``-p``)
with PX4's own flight beside ours enter the table; the others are kept, listed
by their arguments.
"""

import json
import os

from ..params.nodes import PX4_SIH_FILES

FILE = os.path.join('benchmarks', 'px4_sitl.json')
SHIPPED = PX4_SIH_FILES  # the controller's parameter files of the configuration on record
FLOWN = ('dtdo_attitude', 'config', 'third_party', 'setup.py', 'requirements.txt')  # what flies
COMMAND = 'dtdo bench px4 --px4 DIR --save'
FIGURES = ('post_fault_rms', 'post_fault_peak', 'wave_rms_before_fault')


def machine():
    """Return the processor's name (``/proc/cpuinfo``) and its core count, for the record."""
    name = ''
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as fh:
            name = next((ln.split(':', 1)[1].strip() for ln in fh
                         if ln.startswith('model name')), '')
    except OSError:
        pass
    return f'{name or "unknown processor"}, {os.cpu_count()} cores'


def _pilot(flight):
    """Return the figures of one pilot's flight worth keeping (no per-second trace)."""
    if not flight or not flight.get('flown'):
        return {'flown': False}
    out = {'flown': True, **{k: flight[k] for k in FIGURES}}
    truth = flight.get('truth', {})
    out['truth'] = {k: truth[k] for k in (*FIGURES, 'clock_check_rad') if k in truth} \
        if truth.get('available') else None
    err = flight.get('estimate_error')
    out['estimate_error'] = {k: err[k] for k in ('post_fault_rms', 'post_fault_mean',
                                                 'post_fault_change_rms') if k in err} \
        if err else None
    out['odometry_gap_p95_ms'] = flight['odometry_gap_ms']['p95']
    out['exit_codes'] = flight['exit_codes']
    return out


def commit(root):
    """
    Return the short git commit of ``root`` (the code flown), or '' outside a checkout.

    ``-dirty`` is appended when a tracked file of what flies (:data:`FLOWN`: the
    package, its configuration) differs from it, as ``git describe --dirty`` does:
    the record then says the flight did not fly that commit alone. The records and
    documents (this bench's own ``--save`` among them) do not count.
    """
    import subprocess

    try:
        head = subprocess.run(['git', '-C', root, 'rev-parse', '--short', 'HEAD'],
                              capture_output=True, text=True, check=True).stdout.strip()
        changed = subprocess.run(['git', '-C', root, 'status', '--porcelain',
                                  '--untracked-files=no', '--', *FLOWN],
                                 capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ''
    return head + ('-dirty' if changed else '')


def shipped(controller_args):
    """Tell whether ``controller_args`` are the :data:`SHIPPED` files and nothing else."""
    args = list(controller_args)
    files = args[1::2]
    return (len(args) == 2 * len(SHIPPED) and all(a == '--params-file' for a in args[0::2])
            and all(f == s or f.endswith('/' + s) for f, s in zip(files, SHIPPED)))


def summary(result, date, machine='', code=''):
    """Return the record of one ``dtdo bench px4`` run (its result as returned)."""
    args, noise = result['controller_args'], result.get('sih_noise_scale') or {}
    out = {'date': date, 'commit': code, 'machine': machine, 'fault': result['fault'],
           'controller_args': args,
           'shipped': shipped(args) and all(v == 1.0 for v in noise.values()),
           'dtdo': _pilot(result.get('dtdo')), 'px4': _pilot(result.get('px4'))}
    if noise:
        out['sih_noise_scale'] = noise
    return out


def on_record(root):
    """Return the runs on record under ``root`` (an empty list without the file)."""
    try:
        with open(os.path.join(root, FILE), encoding='utf-8') as fh:
            return json.load(fh)['runs']
    except FileNotFoundError:
        return []


def record(root, result, date, machine='', code=''):
    """Add a run to ``benchmarks/px4_sitl.json`` under ``root``; return the runs on record."""
    runs = on_record(root) + [summary(result, date, machine, code)]
    os.makedirs(os.path.join(root, 'benchmarks'), exist_ok=True)
    with open(os.path.join(root, FILE), 'w', encoding='utf-8') as fh:
        json.dump({'runs': runs}, fh, indent=1, sort_keys=True)
        fh.write('\n')
    return runs


def _compared(runs):
    """Return the runs of the shipped configuration with both pilots flown and the truth read."""
    return [r for r in runs if r['shipped'] and r['dtdo']['flown'] and r['px4']['flown']
            and r['dtdo']['truth'] and r['px4']['truth']]


def _axes(v):
    return ' / '.join(f'{x:.3f}' for x in v)


def _span(values, digits=3):
    """Return 'lo-hi' per axis of a list of 3-vectors, joined by ' / '."""
    return ' / '.join(f'{min(v[j] for v in values):.{digits}f}-'
                      f'{max(v[j] for v in values):.{digits}f}' for j in range(3))


def _ratio(run, key=None):
    """Return PX4's own RMS over ours per axis: on the odometry, or on ``key`` ('truth')."""
    def rms(flight):
        return (flight[key] if key else flight)['post_fault_rms']
    return [b / a for a, b in zip(rms(run['dtdo']), rms(run['px4']))]


def render(runs):
    """Return the BENCHMARKS.md section of the runs on record (lines)."""
    compared = _compared(runs)
    lines = ['## PX4 SITL: ours and PX4\'s own through the same rotor fault', '',
             'Recorded, not re-flown here (CI has no PX4): `' + COMMAND + '` on PX4 SITL\'s SIH '
             'quadrotor (docs/px4.md). Ours: `px4_bridge` and `controller` with '
             + ', '.join(f'`{f}`' for f in SHIPPED[:-1]) + f' and `{SHIPPED[-1]}`, offboard '
             '`thrust_and_torque`; PX4\'s own: its attitude and rate controllers with the '
             'gains it ships, offboard `attitude`, the same reference and altitude hold. At '
             '15 s PX4\'s allocator is told rotor 1 is twice as strong (`CA_ROTOR0_CT` 13). '
             'RMS (rad, roll / pitch / yaw) from 1 s after the fault: of PX4\'s estimate (the '
             'odometry both pilots fly on) and of SIH\'s ground truth (from PX4\'s own log, at '
             'each odometry sample\'s instant).', '']
    if not compared:
        return lines + ['No run on record.', '']
    lines += ['| date, commit | ours, odometry | ours, truth | PX4\'s own, odometry | '
              'PX4\'s own, truth | PX4 / ours, truth | '
              'PX4\'s estimate off the truth (our flight) |',
              '|---|---|---|---|---|---|---|']
    for r in compared:
        ours, theirs = r['dtdo'], r['px4']
        lines.append(f'| {r["date"]}, {r.get("commit") or "?"} | '
                     f'{_axes(ours["post_fault_rms"])} | '
                     f'{_axes(ours["truth"]["post_fault_rms"])} | '
                     f'{_axes(theirs["post_fault_rms"])} | '
                     f'{_axes(theirs["truth"]["post_fault_rms"])} | '
                     f'{" / ".join(f"{x:.1f}" for x in _ratio(r, "truth"))} | '
                     f'{_axes(ours["estimate_error"]["post_fault_rms"])} |')
    odo, tru = [_ratio(r) for r in compared], [_ratio(r, 'truth') for r in compared]
    lines += ['', f'Over {len(compared)} runs ours is {min(map(min, tru)):.1f}-'
              f'{max(map(max, tru)):.1f}x tighter than PX4\'s own against the truth and '
              f'{min(map(min, odo)):.1f}-{max(map(max, odo)):.1f}x on the odometry, on every '
              'axis. The goal of 2e-3 rad in roll and pitch is not met: ours is at '
              f'{_span([r["dtdo"]["post_fault_rms"] for r in compared])} on the odometry, and '
              'PX4\'s estimate is itself '
              f'{_span([r["dtdo"]["estimate_error"]["post_fault_rms"] for r in compared])} off '
              'the truth. What keeps it from the goal is SIH\'s gyro noise (0.14 / 0.07 / 0.03 '
              'rad/s a sample when armed, fixed in sih.cpp): docs/px4.md flies SIH with it '
              'scaled down and zeroed.']
    floors = [r['dtdo']['estimate_error']['post_fault_change_rms'] for r in compared
              if 'post_fault_change_rms' in r['dtdo']['estimate_error']]
    if floors:
        lines[-1] += (' How far the estimate moves off the truth within the 40 ms a command '
                      'takes to act, which no pilot flying it can answer, was '
                      f'{_span(floors, 4)} in our flights ({len(floors)} of the runs).')
    others = [r for r in runs if r not in compared]
    if others:
        lines += ['', f'Other runs on record ({len(others)}): other parameters, one pilot '
                  'only, or a configuration no longer shipped (its `note`); their figures are '
                  'in `' + FILE + '`.']
    return lines + ['']


def readme_table(runs):
    """Return the README's SITL table: the ranges over the compared runs (lines)."""
    compared = _compared(runs)
    if not compared:
        return []
    rows = [('ours', 'dtdo'), ('PX4\'s own, shipped gains', 'px4')]
    out = [f'| SITL, {len(compared)} runs | odometry (rad) | SIH\'s ground truth (rad) |',
           '|---|---|---|']
    for label, key in rows:
        out.append(f'| {label} | {_span([r[key]["post_fault_rms"] for r in compared])} | '
                   f'{_span([r[key]["truth"]["post_fault_rms"] for r in compared])} |')
    return out


__all__ = ['COMMAND', 'FILE', 'SHIPPED', 'commit', 'machine', 'on_record', 'readme_table',
           'record', 'render', 'shipped', 'summary']
