"""
Seeded white measurement noise, counter-based: keyed by (seed, run, sample).

A run's noise depends only on its seed, its run index and the sample index,
never on the batch, process or cluster that simulates it, so ``dtdo sim``
(run 0), a one-run batch and run 0 of a Monte Carlo draw see the same noise.
The generator is splitmix64 of the counter, then Box-Muller.
"""

import numpy as np

from ..core.validation import positive, positive_vector

_M1, _M2, _G = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB), \
    np.uint64(0x9E3779B97F4A7C15)
_SEED_STRIDE = np.int64(1_000_003)


def gaussian(keys, step, m):
    """Return (n, m) standard normals that depend only on (key, step, column)."""
    half = (m + 1) // 2
    ctr = (keys.astype(np.uint64)[:, None] * _G
           + np.uint64(step * 2 * half) + np.arange(2 * half, dtype=np.uint64)[None, :])
    z = ctr ^ (ctr >> np.uint64(30))
    z = z * _M1
    z = z ^ (z >> np.uint64(27))
    z = z * _M2
    z = z ^ (z >> np.uint64(31))
    u = ((z >> np.uint64(11)).astype(np.float64) + 0.5) * (1.0 / 9007199254740992.0)
    u1, u2 = u[:, :half], u[:, half:]
    r = np.sqrt(-2.0 * np.log(u1))
    return np.concatenate([r * np.cos(2 * np.pi * u2), r * np.sin(2 * np.pi * u2)], 1)[:, :m]


class SensorNoise:
    """
    Gaussian noise on the attitude (rad) and the rates (rad/s) of n runs.

    Parameters
    ----------
    angle_std, rate_std : float or array (n,)
        Standard deviations (>= 0).
    seed : int
        Seed shared by the runs.
    run_ids : array of int, optional
        Index of each run (default 0..n-1); the noise of a run depends only
        on (seed, run id, sample index).
    rate_axes : sequence of 3 floats, optional
        Multiplies ``rate_std`` per body axis (x, y, z), for a gyro whose axes
        differ (PX4's SIH draws 0.14 / 0.07 / 0.03 rad/s). Default: equal.

    """

    def __init__(self, angle_std=0.0, rate_std=0.0, seed=0, run_ids=None, rate_axes=None):
        a, r = np.asarray(angle_std, dtype=float), np.asarray(rate_std, dtype=float)
        for name, v in (('noise.angle_std', a), ('noise.rate_std', r)):
            for x in v.reshape(-1):
                positive(name, x, allow_zero=True)
        n = max(a.size, r.size) if run_ids is None else len(run_ids)
        self.run_ids = np.arange(n, dtype=np.int64) if run_ids is None else \
            np.asarray(run_ids, dtype=np.int64)
        self.angle_std = np.broadcast_to(a, (len(self.run_ids),))[:, None]
        self.rate_std = np.broadcast_to(r, (len(self.run_ids),))[:, None]
        if rate_axes is not None:
            axes = positive_vector('rate_axes', rate_axes, 3, allow_zero=True)
            self.rate_std = self.rate_std * np.asarray(axes)[None, :]
        self.keys = self.run_ids + _SEED_STRIDE * np.int64(seed)
        self.active = bool(np.any(a > 0.0) or np.any(r > 0.0))

    def sample(self, k):
        """Return (attitude noise, rate noise) of sample ``k``, each (n, 3), or zeros."""
        if not self.active:
            z = np.zeros((len(self.keys), 3))
            return z, z
        g = gaussian(self.keys, int(k), 6)
        return self.angle_std * g[:, :3], self.rate_std * g[:, 3:]
