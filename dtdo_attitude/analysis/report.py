"""
Figures a reader of the paper expects, drawn headless (Matplotlib, Agg).

Every function takes named arrays (a :class:`~dtdo_attitude.simulate.SimulationResult`
or the same fields read from a bag) and writes one PNG.
"""

import os

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

AXES = ('roll', 'pitch', 'yaw')


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _fault_line(ax, fault_time):
    if fault_time is not None:
        ax.axvline(fault_time, color='0.5', ls=':', lw=1)


def attitude(path, t, attitude, reference, fault_time=None, title='Attitude'):
    """Attitude vs reference, one panel per axis."""
    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(8, 6.5))
    for j, ax in enumerate(axs):
        ax.plot(t, reference[:, j], 'k--', lw=1.2, label='reference')
        ax.plot(t, attitude[:, j], lw=1.0, label='attitude')
        _fault_line(ax, fault_time)
        ax.set_ylabel(f'{AXES[j]} (rad)')
        ax.grid(alpha=0.3)
    axs[0].legend(loc='lower right')
    axs[0].set_title(title)
    axs[-1].set_xlabel('time (s)')
    return _save(fig, path)


def tracking_error(path, series, fault_time=None):
    """Tracking error per axis for several runs (label -> (t, error)), log scale."""
    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(8, 6.5))
    for label, (t, err) in series.items():
        for j, ax in enumerate(axs):
            ax.semilogy(t, abs(err[:, j]) + 1e-12, lw=0.9, label=label)
    for j, ax in enumerate(axs):
        _fault_line(ax, fault_time)
        ax.set_ylabel(f'|e {AXES[j]}| (rad)')
        ax.grid(alpha=0.3, which='both')
    axs[0].legend(loc='upper right')
    axs[0].set_title('Tracking error X1 - X1d')
    axs[-1].set_xlabel('time (s)')
    return _save(fig, path)


def disturbance(path, t, d2_true, d2_hat, fault_time=None):
    """Plot the estimated vs true lumped disturbance, in control units, per axis."""
    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(8, 6.5))
    for j, ax in enumerate(axs):
        ax.plot(t, d2_true[:, j], 'k', lw=1.6, label='true D2/(T0 beta)')
        ax.plot(t, d2_hat[:, j], 'C1--', lw=1.0, label='DTDO estimate')
        _fault_line(ax, fault_time)
        ax.set_ylabel(f'{AXES[j]} (ctrl units)')
        ax.grid(alpha=0.3)
    axs[0].legend(loc='lower right')
    axs[0].set_title('Lumped disturbance D2 and its DTDO estimate')
    axs[-1].set_xlabel('time (s)')
    return _save(fig, path)


def commands(path, t, command, fault_time=None):
    """Control commands U per axis."""
    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(8, 6.5))
    units = ('N', 'N', 'N m')
    for j, ax in enumerate(axs):
        ax.plot(t, command[:, j], lw=0.9)
        _fault_line(ax, fault_time)
        ax.set_ylabel(f'U{j + 1} ({units[j]})')
        ax.grid(alpha=0.3)
    axs[0].set_title('Control commands')
    axs[-1].set_xlabel('time (s)')
    return _save(fig, path)


def histogram(path, values, xlabel, title):
    """Histogram of one series (e.g. the controller tick period)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.hist(values, bins=60)
    ax.set_xlabel(xlabel)
    ax.set_ylabel('count')
    ax.set_title(title)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def simulation_figures(out_dir, result, comparison=None):
    """Write the four figures of a simulation (and its no-observer comparison)."""
    os.makedirs(out_dir, exist_ok=True)
    ft = result.scenario.fault_time
    paths = [attitude(os.path.join(out_dir, 'attitude.png'), result.t, result.attitude,
                      result.reference, ft,
                      f'Attitude vs reference ({result.scenario.name}, {result.scenario.plant} '
                      f'plant, {result.scenario.gains.discretization})')]
    series = {('with DTDO' if result.scenario.gains.use_observer else 'without DTDO'):
              (result.t, result.tracking_error)}
    if comparison is not None:
        series['without DTDO'] = (comparison.t, comparison.tracking_error)
    paths.append(tracking_error(os.path.join(out_dir, 'tracking_error.png'), series, ft))
    paths.append(disturbance(os.path.join(out_dir, 'disturbance_estimate.png'), result.t,
                             result.d2_true, result.d2_hat, ft))
    paths.append(commands(os.path.join(out_dir, 'commands.png'), result.t, result.command, ft))
    return paths
