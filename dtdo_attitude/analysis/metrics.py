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

from ..core.euler import wrapped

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


# Tolerances of the figures when a recorded set is compared with a recomputed one (rtol, atol).
# The spectral radius is an eigenvalue, of a repeated pole for the node's gains: its 8th digit
# differs between BLAS builds and processors (0.7000000124 against 0.7000000047 seen); the
# rest are reductions over thousands of samples, whose summation order numpy may change.
TOLERANCES = {'spectral_radius': (0.0, 1e-6), 'duration': (0.0, 1e-9),
              'fault_time': (0.0, 1e-9)}
DEFAULT_TOLERANCE = (1e-9, 1e-15)


def differences(got, want, tolerances=None):
    """
    Return the keys (with both values) where two metrics mappings differ beyond tolerance.

    Strings, booleans and None compare exactly; numbers (and per-axis lists of them)
    within :data:`TOLERANCES`, else :data:`DEFAULT_TOLERANCE`: never exactly, as a value
    out of an eigenvalue, a solve or a reduction is not reproducible to the last bit.
    """
    tolerances = {**TOLERANCES, **(tolerances or {})}
    out = []
    for key in sorted(set(got) | set(want)):
        a, b = got.get(key), want.get(key)
        rtol, atol = tolerances.get(key, DEFAULT_TOLERANCE)
        if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) and len(a) == len(b):
            same = all(_close(x, y, rtol, atol) for x, y in zip(a, b))
        else:
            same = _close(a, b, rtol, atol)
        if not same:
            out.append((key, a, b))
    return out


def _close(a, b, rtol, atol):
    numbers = (int, float)
    if isinstance(a, bool) or isinstance(b, bool) or not (isinstance(a, numbers) and
                                                          isinstance(b, numbers)):
        return a == b
    return math.isclose(a, b, rel_tol=rtol, abs_tol=atol)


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


def truth_error(t_truth, attitude, t_reference, reference):
    """
    Return ``(t, error)``: the plant's true attitude minus the reference at the plant's time.

    The reference (its own stamps) is interpolated linearly at each truth stamp
    it brackets; each angle's error is wrapped to (-pi, pi]. This, not the
    controller's ``tracking_error``, is the figure of record: a controller that
    misjudges its own state cannot hide it here.

    Parameters
    ----------
    t_truth, t_reference : array (n,), (m,)
        Stamps (s, one clock), increasing.
    attitude, reference : array (n, 3), (m, 3)
        ZYX Euler angles (rad).

    """
    t_truth, t_reference = np.asarray(t_truth, float), np.asarray(t_reference, float)
    attitude, reference = np.asarray(attitude, float), np.asarray(reference, float)
    if len(t_reference) < 2:
        return np.zeros(0), np.zeros((0, 3))
    keep = (t_truth >= t_reference[0]) & (t_truth <= t_reference[-1])
    t = t_truth[keep]
    ref = np.column_stack([np.interp(t, t_reference, reference[:, j]) for j in range(3)])
    e = attitude[keep] - ref
    return t, wrapped(e)
