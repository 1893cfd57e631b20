"""
Offline closed loop of one vehicle: plant, sensor noise, input delay, controller, reference.

:func:`simulate` runs one :class:`~dtdo_attitude.params.scenario.Scenario`
with the same plant classes, noise and delay line as the batch engine (n = 1)
and returns a :class:`SimulationResult` with named arrays; divergence stops
the run and is reported, never raised as a NaN traceback.
"""

from dataclasses import dataclass

import numpy as np

from . import build
from ..analysis import metrics as metrics_mod
from ..core.controller import DtdoController
from ..core.defaults import DIVERGENCE_BOUND
from ..core.exceptions import StateError
from ..core.types import AttitudeState
from .plants import InputDelay
from .references import preview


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
    spectral_radius : float
        Of the linearised loop (:func:`dtdo_attitude.sim.build.spectral_radius`).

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
        """Return the contract's :class:`~dtdo_attitude.analysis.metrics.Metrics`."""
        s = self.scenario
        return metrics_mod.compute(
            scenario=s.name, plant=s.plant, discretization=s.gains.discretization,
            observer=s.gains.use_observer, duration=s.duration, fault_time=s.fault_time,
            diverged=self.diverged, spectral_radius=self.spectral_radius, t=self.t,
            tracking_error=self.tracking_error, command=self.command,
            d2_true=self.d2_true, d2_hat=self.d2_hat)


def simulate(scenario, controller=None):
    """
    Run ``scenario`` in closed loop and return a :class:`SimulationResult`.

    Parameters
    ----------
    scenario : Scenario
        What to run.
    controller : AttitudeController, optional
        Defaults to the scenario's DTDO controller; any object of the
        controller protocol works (baselines through ``ScalarAdapter``).

    """
    plant = build.plant(scenario)
    ctrl = DtdoController(scenario.model, scenario.gains) if controller is None else controller
    noise = build.noise(scenario)
    reference = build.reference(scenario.reference)
    t0 = scenario.model.sample_period
    delay = InputDelay(scenario.input_delay, 1, t0)
    n = int(round(scenario.duration / t0))
    arrays = {k: np.full((n, 3), np.nan) for k in
              ('attitude', 'rates', 'reference', 'command', 'd2_hat', 'd2_true')}
    diverged, message, kept = False, f'completed {scenario.duration:g} s', n
    has_status = hasattr(ctrl, 'status') and hasattr(ctrl.status, 'd2_hat_command')
    for k in range(n):
        t = k * t0
        x1, x2 = plant.attitude[0], plant.rates[0]
        if plant.out_of_bounds()[0]:
            diverged, kept = True, k
            message = f'diverged at t = {t:.3f} s: |state| exceeded {DIVERGENCE_BOUND:g}'
            break
        ref = preview(reference, t, t0)
        na, nr = noise.sample(k)
        meas = AttitudeState(tuple((x1 + na[0]).tolist()), tuple((x2 + nr[0]).tolist()))
        try:
            u = ctrl.update(meas, ref)
        except StateError as exc:
            diverged, kept, message = True, k, f'diverged at t = {t:.3f} s: {exc}'
            break
        if delay.active:
            previous, current = delay.push(np.array([u]))
            plant.advance(current, t0, previous, delay.switch)
        else:
            plant.advance(u, t0)
        arrays['attitude'][k] = x1
        arrays['rates'][k] = x2
        arrays['reference'][k] = ref.angles[0]
        arrays['command'][k] = u
        arrays['d2_true'][k] = plant.last_disturbance[0]
        if has_status:
            arrays['d2_hat'][k] = ctrl.status.d2_hat_command
    cut = {k: v[:kept] for k, v in arrays.items()}
    return SimulationResult(
        scenario=scenario, t=np.arange(kept) * t0,
        tracking_error=cut['attitude'] - cut['reference'],
        diverged=diverged, message=message,
        spectral_radius=build.spectral_radius(scenario), **cut)
