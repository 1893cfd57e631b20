"""
Offline closed loop: plant, sensor noise, input delay, controller, reference.

:func:`simulate` runs one :class:`~dtdo_attitude.scenario.Scenario` and returns
a :class:`SimulationResult` with named arrays; divergence stops the run and is
reported, never raised as a NaN traceback.
"""

import math
from dataclasses import dataclass

import numpy as np

from . import metrics as metrics_mod
from .exceptions import StateError
from .references import preview
from .stability import analyze
from .types import AttitudeState

DIVERGENCE_BOUND = 1e3  # rad or rad/s; beyond this the run is declared diverged


@dataclass(frozen=True)
class SimulationResult:
    """
    Time series of one run, sample k at ``t[k] = k T0``.

    Attributes
    ----------
    t : ndarray (n,)
        Sample times (s).
    attitude, rates : ndarray (n, 3)
        True plant state at sample k (rad, rad/s).
    reference : ndarray (n, 3)
        X1d(k) (rad).
    tracking_error : ndarray (n, 3)
        X1 - X1d (rad).
    command : ndarray (n, 3)
        U(k) sent to the plant (control units).
    d2_hat : ndarray (n, 3)
        D2_hat(k) / (T0 beta), equivalent additive input (control units).
    d2_true : ndarray (n, 3)
        True lumped disturbance over [t_k, t_k+1) in the same units.
    diverged : bool
        True if the state left the bound or stopped being finite.
    message : str
        One line on how the run ended.

    """

    scenario: object
    t: np.ndarray
    attitude: np.ndarray
    rates: np.ndarray
    reference: np.ndarray
    tracking_error: np.ndarray
    command: np.ndarray
    d2_hat: np.ndarray
    d2_true: np.ndarray
    diverged: bool
    message: str
    spectral_radius: float

    def metrics(self):
        """Return the contract's :class:`~dtdo_attitude.metrics.Metrics`."""
        s = self.scenario
        return metrics_mod.compute(
            scenario=s.name, plant=s.plant, discretization=s.gains.discretization,
            observer=s.gains.use_observer, duration=s.duration, fault_time=s.fault_time,
            diverged=self.diverged, spectral_radius=self.spectral_radius, t=self.t,
            tracking_error=self.tracking_error, command=self.command,
            d2_true=self.d2_true, d2_hat=self.d2_hat)


def scenario_spectral_radius(scenario):
    """Linear spectral radius of the scenario's loop (plant sampling, delay, mismatch)."""
    sampling = 'euler' if scenario.plant == 'euler' else 'zoh'
    return analyze(scenario.model, scenario.gains, sampling, scenario.input_delay,
                   scenario.inertia_scale).spectral_radius


def _finite_bounded(state):
    return all(math.isfinite(v) and abs(v) < DIVERGENCE_BOUND
               for v in (*state.attitude, *state.rates))


def simulate(scenario, controller=None):
    """
    Run ``scenario`` in closed loop and return a :class:`SimulationResult`.

    Parameters
    ----------
    scenario : Scenario
        What to run.
    controller : AttitudeController, optional
        Defaults to the scenario's DTDO controller; any object of the
        controller protocol works (baselines).

    """
    plant = scenario.make_plant()
    ctrl = scenario.make_controller() if controller is None else controller
    noise = scenario.make_noise()
    t0 = scenario.model.sample_period
    n = int(round(scenario.duration / t0))
    delay_steps = int(math.floor(scenario.input_delay + 1e-12))
    frac = scenario.input_delay - delay_steps
    # Commands not yet applied, oldest first: the plant sees buffer[0] for frac*T0,
    # then buffer[1]. Starts at zero input (the vehicle was at rest).
    buffer = [(0.0, 0.0, 0.0)] * (delay_steps + 1)
    arrays = {k: np.full((n, 3), np.nan) for k in
              ('attitude', 'rates', 'reference', 'command', 'd2_hat', 'd2_true')}
    diverged, message, kept = False, f'completed {scenario.duration:g} s', n
    has_status = hasattr(ctrl, 'status') and hasattr(ctrl.status, 'd2_hat_command')
    for k in range(n):
        t = k * t0
        state = plant.state
        if not _finite_bounded(state):
            diverged, kept = True, k
            message = f'diverged at t = {t:.3f} s: |state| exceeded {DIVERGENCE_BOUND:g}'
            break
        ref = preview(scenario.reference, t, t0)
        da, dr = noise.sample()
        meas = AttitudeState(tuple(state.attitude[j] + da[j] for j in range(3)),
                             tuple(state.rates[j] + dr[j] for j in range(3)))
        try:
            u = ctrl.update(meas, ref)
        except StateError as exc:
            diverged, kept, message = True, k, f'diverged at t = {t:.3f} s: {exc}'
            break
        buffer.append(u)
        old, new = buffer.pop(0), buffer[0]
        if frac > 0.0:
            plant.advance(old, frac * t0)
            d_true = plant.last_disturbance
            plant.advance(new, (1.0 - frac) * t0)
            plant.last_disturbance = d_true
        else:
            plant.advance(new, t0)
        arrays['attitude'][k] = state.attitude
        arrays['rates'][k] = state.rates
        arrays['reference'][k] = ref.angles[0]
        arrays['command'][k] = u
        arrays['d2_true'][k] = plant.last_disturbance
        if has_status:
            arrays['d2_hat'][k] = ctrl.status.d2_hat_command
    cut = {k: v[:kept] for k, v in arrays.items()}
    return SimulationResult(
        scenario=scenario, t=np.arange(kept) * t0,
        tracking_error=cut['attitude'] - cut['reference'],
        diverged=diverged, message=message,
        spectral_radius=scenario_spectral_radius(scenario), **cut)
