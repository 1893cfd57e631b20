"""
The metrics JSON of DESIGN.md §3, computed the same way from simulations and bags.

Pre/post fault: samples with t < fault_time / t >= fault_time. Errors are in
rad per axis (roll, pitch, yaw); the estimation error is the true lumped D2
minus D2_hat, both as an equivalent additive input in control units.
Undefined figures (no fault, no samples) are ``null``, never NaN.
"""

import json
import math
from dataclasses import asdict, dataclass

import numpy as np

KEYS = ('scenario', 'plant', 'discretization', 'observer', 'duration', 'fault_time', 'diverged',
        'spectral_radius', 'rms_error_pre_fault', 'rms_error_post_fault', 'max_error_post_fault',
        'rms_estimation_error_post_fault', 'max_abs_command')


@dataclass(frozen=True)
class Metrics:
    """One run's figures (field names are the JSON keys)."""

    scenario: str
    plant: str
    discretization: str
    observer: bool
    duration: float
    fault_time: object
    diverged: bool
    spectral_radius: object
    rms_error_pre_fault: object
    rms_error_post_fault: object
    max_error_post_fault: object
    rms_estimation_error_post_fault: object
    max_abs_command: object

    def to_dict(self):
        """Return the JSON-ready mapping in the contract's key order."""
        d = asdict(self)
        return {k: d[k] for k in KEYS}

    def to_json(self, indent=2):
        """Return the JSON text."""
        return json.dumps(self.to_dict(), indent=indent)


def _clean(values):
    """Per-axis list of floats with non-finite entries turned into None."""
    if values is None:
        return None
    return [float(v) if math.isfinite(v) else None for v in values]


def _rms(x):
    return None if len(x) == 0 else _clean(np.sqrt(np.mean(np.square(x), axis=0)))


def _max_abs(x):
    return None if len(x) == 0 else _clean(np.max(np.abs(x), axis=0))


def compute(*, scenario, plant, discretization, observer, duration, fault_time, diverged,
            spectral_radius, t, tracking_error, command, d2_true=None, d2_hat=None,
            estimate_t=None):
    """Return :class:`Metrics` from time series (arrays of shape (n,) and (n, 3))."""
    t = np.asarray(t, dtype=float)
    err = np.asarray(tracking_error, dtype=float).reshape(-1, 3)
    cut = np.inf if fault_time is None else float(fault_time)
    pre, post = t < cut, t >= cut
    est = None
    est_post = post if estimate_t is None else np.asarray(estimate_t, dtype=float) >= cut
    if d2_true is not None and d2_hat is not None and np.any(est_post):
        est = _rms(np.asarray(d2_true)[est_post] - np.asarray(d2_hat)[est_post])
    radius = None if spectral_radius is None or not math.isfinite(spectral_radius) \
        else float(spectral_radius)
    return Metrics(scenario=scenario, plant=plant, discretization=discretization,
                   observer=bool(observer), duration=float(duration),
                   fault_time=None if fault_time is None else float(fault_time),
                   diverged=bool(diverged), spectral_radius=radius,
                   rms_error_pre_fault=_rms(err[pre]), rms_error_post_fault=_rms(err[post]),
                   max_error_post_fault=_max_abs(err[post]),
                   rms_estimation_error_post_fault=est,
                   max_abs_command=_max_abs(np.asarray(command, dtype=float).reshape(-1, 3)))
