r"""
Identify inertia, motor time constant and input delay from one flight's Imu and torque.

Per axis :math:`i`, near hover, the body rate answers the torque command
:math:`u_i` (N m, stamped at the tick that sent it) through the input delay
:math:`d` and a first-order motor lag :math:`\tau` (rotor speed, hence thrust and
moment, for small signals):

.. math::

    J_i \dot\omega_i = x_i(t) - c_i \omega_i + \delta_i(t), \qquad
    \tau \dot x_i = u_i(t - d) - x_i,

with :math:`c_i` the aerodynamic rate damping (rotor drag and blade flapping
oppose a body rate: RotorPy's rotor drag gives its crazyflie
:math:`c_i / J_i` of 0.3-0.5 /s; a rigid body in vacuum has none) and
:math:`\delta_i` a slowly varying remainder (the gyroscopic term, a
disturbance, a trim error). Integrated, the Imu's rate at its stamp
:math:`t_k` is linear in :math:`1/J_i` and :math:`\gamma_i = c_i/J_i^2` for given
:math:`(\tau, d)`:

.. math::

    \omega_i(t_k) = \omega_{0,s} + b_s (t_k - t_s) + J_i^{-1} C_\tau(t_k - d)
    - \gamma_i D_\tau(t_k - d) + e_k,
    \qquad C_\tau(t) = \int_0^t x_i, \quad D_\tau(t) = \int_0^t C_\tau,

over segments :math:`s` of ``segment`` seconds, each with its own start value
and drift (they absorb :math:`\delta_i`). Within a segment the damping's
:math:`-(c_i/J_i)\int\omega_i` is, to first order in :math:`c_i/J_i` times the
segment, :math:`-\gamma_i D_\tau` less a line, :math:`\gamma_i = c_i / J_i^2`: a
regressor made of commands only, so the rate's noise cannot bias it (a sum of the
measured rates did: 4% low on the inertia). Left out, the damping of RotorPy's
crazyflie put its inertia 2.3% high and its motor time constant 2.4% low, each
truth outside its interval. This output-error form needs no
derivative of a noisy rate; in closed loop it stays unbiased because a
command never depends on the noise of a sample measured after it was sent.
:math:`1/J_i` and :math:`\gamma_i` are solved in closed form; :math:`(\tau, d)`, shared
by the axes (one set of motors, one link), minimize the profile likelihood
:math:`\sum_i (N_i / 2) \ln \mathrm{RSS}_i(\tau, d)` (each axis its own noise).
Each 95% interval comes from the cluster-robust (sandwich) covariance over
:math:`\tau, d` and every :math:`1/J_i` together, the segments as clusters: a
motor lag traded against inertia widens both, and a model error that colours
the residuals widens them too.

The integral is exact on a fine grid (the command is piecewise constant, its
cumulative integral interpolated exactly; the lag is the exact zero-order hold
of each cell), and :math:`C_\tau` is interpolated at :math:`t_k - d`, so the delay
is continuous, not a multiple of any period.

References
----------
L. Ljung, *System Identification: Theory for the User*, 2nd ed., 1999: sections 4.3
(output error), 9.2-9.4 (the covariance of the estimate); A. C. Cameron and D. L.
Miller, "A practitioner's guide to cluster-robust inference", J. Human Resources 50(2),
2015 (the sandwich over clusters).

"""

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize, signal, stats

from ..core.exceptions import IdentificationError

AXES = ('roll', 'pitch', 'yaw')
KEYS = ('ixx', 'iyy', 'izz')
GRID_STEP = 2.5e-4         # s: the fine grid the integral is exact on
TAU_MAX, DELAY_MAX = 0.25, 0.06  # s: the search box
CHI2 = float(stats.chi2.ppf(0.95, 1))
MAX_RELATIVE_CI = 0.25     # an inertia interval wider than +-25%: not identified
MIN_ROWS = 200


@dataclass(frozen=True)
class Identification:
    """
    What one flight identified.

    Attributes
    ----------
    inertia : ndarray (3,)
        :math:`J_{xx}, J_{yy}, J_{zz}` (kg m^2); NaN where not identified.
    inertia_ci : ndarray (3, 2)
        95% intervals.
    motor_time_constant, input_delay : float
        Seconds.
    motor_time_constant_ci, input_delay_ci : tuple of float
        95% intervals (s).
    identified : tuple of bool
        Per axis.
    notes : tuple of str
        Per axis: why an axis was not identified ('' where it was).
    rows : ndarray (3,)
        Imu samples used per axis.
    residual_rms : ndarray (3,)
        RMS of the fit's residual per axis (rad/s): about the gyro noise when the model holds.
    imu_rate : float
        Median Imu rate of the flight (Hz).
    damping : ndarray (3,)
        The aerodynamic rate damping :math:`c_i` (N m s/rad); NaN where not identified.

    """

    inertia: np.ndarray
    inertia_ci: np.ndarray
    motor_time_constant: float
    motor_time_constant_ci: tuple
    input_delay: float
    input_delay_ci: tuple
    identified: tuple
    notes: tuple
    rows: np.ndarray
    residual_rms: np.ndarray
    imu_rate: float
    damping: np.ndarray = field(default_factory=lambda: np.full(3, math.nan))
    extra: dict = field(default_factory=dict, compare=False)

    def as_json(self):
        """Return the ``dtdo identify --json`` mapping (keys ``ixx`` ... and ``<key>_ci``)."""
        out = {}
        for i, key in enumerate(KEYS):
            ok = self.identified[i]
            out[key] = float(self.inertia[i]) if ok else None
            out[f'{key}_ci'] = [float(v) for v in self.inertia_ci[i]] if ok else None
        out['motor_time_constant'] = float(self.motor_time_constant)
        out['motor_time_constant_ci'] = [float(v) for v in self.motor_time_constant_ci]
        out['input_delay'] = float(self.input_delay)
        out['input_delay_ci'] = [float(v) for v in self.input_delay_ci]
        out['identified'] = dict(zip(AXES, map(bool, self.identified)))
        out['notes'] = {a: n for a, n in zip(AXES, self.notes) if n}
        out['rows'] = dict(zip(AXES, map(int, self.rows)))
        out['residual_rms'] = dict(zip(AXES, map(float, self.residual_rms)))
        out['imu_rate_hz'] = float(self.imu_rate)
        out['damping'] = dict(zip(AXES, (float(v) if ok and math.isfinite(v) else None
                                         for v, ok in zip(self.damping, self.identified))))
        for key in ('actuator', 'command_time', 'transport_median', 'delay_after_arrival',
                    'damping_at_zero'):
            if key in self.extra:
                out[key] = self.extra[key]
        return out


class LinearActuator:
    r"""
    The torque itself lags: :math:`\tau \dot x = u(t - d) - x` (the default; any vehicle).

    For a vehicle of unknown rotors; small signals about hover.
    """

    def commanded(self, torque):
        """Return what lags, per command: the torque (M, 3)."""
        return torque

    def cell_integrals(self, mean, tau, lagged):
        """
        Return the torque integral of each grid cell (cells, 3).

        ``mean`` is each cell's mean command, ``lagged`` the lagged state at each cell's
        start (None for no lag).
        """
        if lagged is None:
            return mean * GRID_STEP
        a = math.exp(-GRID_STEP / tau)
        return mean * GRID_STEP + (lagged - mean) * tau * (1.0 - a)


class RotorActuator:
    r"""
    Each rotor's speed lags, thrust is :math:`k_f \Omega^2`: the rotors of a known airframe.

    The torque command is allocated to rotor thrusts by the airframe's mixer
    (hover collective, PX4's desaturation order), each rotor's speed command
    :math:`\sqrt{f/k_f}` lags by :math:`\tau`, and the moment is the allocation
    of :math:`k_f \Omega^2` integrated exactly over each cell. Where large or fast
    commands (a noisy attitude makes the yaw command chatter) swing the rotors
    far from hover or into a limit, a lag of the torque alone is biased; this is
    not.

    Parameters
    ----------
    plant : RigidBodyPlant
        Its ``allocate`` and ``airframe`` (allocation matrix, ``k_f``).

    """

    def __init__(self, plant):
        self.plant = plant
        self.k_f = float(plant.airframe.k_f)
        self.moments = np.asarray(plant.airframe.allocation, float)[1:4]  # (3, 4)

    def commanded(self, torque):
        """Return each rotor's speed command (M, 4) for the torque commands (M, 3)."""
        f, _ = self.plant.allocate(np.asarray(torque, float), np.zeros((len(torque), 3)))
        return np.sqrt(np.maximum(f, 0.0) / self.k_f)

    def cell_integrals(self, mean, tau, lagged):
        """Return the moment integral of each cell (cells, 3) from the rotor speeds."""
        if lagged is None:
            sq = mean * mean * GRID_STEP
        else:
            a = math.exp(-GRID_STEP / tau)
            e = lagged - mean
            sq = (mean * mean * GRID_STEP + 2.0 * mean * e * tau * (1.0 - a) +
                  e * e * 0.5 * tau * (1.0 - a * a))
        return self.k_f * sq @ self.moments.T


class _Axis:
    """One axis' rows, segments and the parts of the regression that do not move."""

    def __init__(self, t, y, segment):
        self.t, self.n = t, len(t)
        seg = np.floor((t - t[0]) / segment).astype(int)
        counts = np.bincount(seg)
        keep = counts[seg] >= 4  # a segment of a few samples says nothing
        self.t, y, seg = t[keep], y[keep], seg[keep]
        _, self.seg = np.unique(seg, return_inverse=True)
        self.n, self.segments = len(self.t), int(self.seg.max()) + 1 if len(self.t) else 0
        self.dof = self.n - 2 * self.segments - 1
        self._tc = self._centre(self.t)
        self._stt = self._sum(self._tc * self._tc)
        self.yr = self._detrend(y)
        self.syy = float(self.yr @ self.yr)

    def _sum(self, v):
        return np.bincount(self.seg, weights=v, minlength=self.segments)

    def _centre(self, v):
        return v - (self._sum(v) / np.bincount(self.seg, minlength=self.segments))[self.seg]

    def _detrend(self, v):
        """Return ``v`` less its per-segment line (start value and drift)."""
        vc = self._centre(v)
        slope = self._sum(self._tc * vc) / np.where(self._stt > 0, self._stt, 1.0)
        return vc - slope[self.seg] * self._tc

    def fit(self, x, z=None):
        r"""
        Return (theta, rss, sxx, gamma) of the rates on ``x`` (C) and ``z`` (D).

        ``theta`` is 1/J, ``gamma`` the damping's c/J^2 (it enters with a minus),
        ``sxx`` the sum of squares of C once D is partialled out (what theta's
        precision rests on). The damping is held to :math:`c \ge 0`: drag opposes
        the rotation. Where the free fit would give a negative one (the damping is
        nearly collinear with the motor lag: a flight whose true delay is 0 put the
        free damping at -1.9e-5 N m s on RotorPy's crazyflie, +5e-6 true, and the
        inertia 10% off), the least squares on the bound is the fit without it,
        returned with ``gamma`` 0.
        """
        xr = self._detrend(x)
        sxx, sxy = float(xr @ xr), float(xr @ self.yr)
        if sxx <= 0.0:
            return 0.0, self.syy, 0.0, 0.0
        if z is not None:
            zr = self._detrend(z)
            sxz, szz, szy = float(xr @ zr), float(zr @ zr), float(zr @ self.yr)
            det = sxx * szz - sxz * sxz
        free = z is not None and szz > 0.0 and det > 1e-12 * sxx * szz
        minus_gamma = (sxx * szy - sxz * sxy) / det if free else 0.0
        if minus_gamma >= 0.0:  # no damping, or c < 0 (it would feed the rate): c = 0
            theta = sxy / sxx
            return theta, max(self.syy - theta * sxy, 1e-300), sxx, 0.0
        theta = (szz * sxy - sxz * szy) / det
        rss = self.syy - theta * sxy - minus_gamma * szy
        return theta, max(rss, 1e-300), det / szz, -minus_gamma


class _Problem:
    """The command on the fine grid and the axes' rows; evaluates the likelihood."""

    def __init__(self, imu_t, imu_w, cmd_t, cmd_u, windows, segment, actuator):
        self.t0, self.actuator = float(cmd_t[0]), actuator
        self.damped = set()  # the axes whose rate damping (gamma) is fitted too
        cmd_u = actuator.commanded(cmd_u)
        grid = np.arange(self.t0, float(imu_t[-1]) + GRID_STEP, GRID_STEP)
        # The exact cumulative integral of the piecewise-constant command, at the grid.
        dt = np.diff(np.append(cmd_t, max(cmd_t[-1], grid[-1]) + GRID_STEP))
        knots = np.concatenate([[0.0], np.cumsum(dt)])  # time since the first command
        k = cmd_u.shape[1]
        cum = np.vstack([np.zeros(k), np.cumsum(cmd_u * dt[:, None], axis=0)])
        at = np.column_stack([np.interp(grid - self.t0, knots, cum[:, j]) for j in range(k)])
        self.grid, self.cell = grid, np.diff(at, axis=0) / GRID_STEP  # each cell's mean
        self.axes = []
        for j in range(3):
            lo, hi = windows[j]
            sel = (imu_t >= max(lo, self.t0 + DELAY_MAX + 0.05)) & (imu_t <= hi)
            self.axes.append(_Axis(imu_t[sel], imu_w[sel, j], segment) if sel.sum() else None)
        self._cache = {}

    def integral(self, tau):
        """Return (C_tau, D_tau) on the grid (3 columns each): the lagged command's integrals."""
        key = round(tau, 12)
        if key in self._cache:
            return self._cache[key]
        u = self.cell
        if tau <= 1e-6:
            per_cell = self.actuator.cell_integrals(u, tau, None)
        else:
            a = math.exp(-GRID_STEP / tau)
            u0 = u[0]
            x = signal.lfilter([0.0, 1.0 - a], [1.0, -a], u - u0, axis=0) + u0  # at cell starts
            per_cell = self.actuator.cell_integrals(u, tau, x)
        c = np.vstack([np.zeros(3), np.cumsum(per_cell, axis=0)])
        d = np.vstack([np.zeros(3), np.cumsum(0.5 * GRID_STEP * (c[1:] + c[:-1]), axis=0)])
        if len(self._cache) > 64:
            self._cache.clear()
        self._cache[key] = c, d
        return c, d

    def regressor(self, tau, delay, j):
        """Return (C_tau, D_tau) at t_k - delay of axis ``j``'s rows (linear on the grid)."""
        pos = (self.axes[j].t - delay - self.grid[0]) / GRID_STEP
        out = []
        for v in self.integral(tau):
            v = v[:, j]
            i = np.clip(pos.astype(np.int64), 0, len(v) - 2)
            out.append(v[i] + (pos - i) * (v[i + 1] - v[i]))
        return out

    def fits(self, tau, delay, axes=None):
        """Return {axis: (theta, rss, sxx, gamma)} at (tau, delay), solved per axis."""
        if axes is None:
            axes = [j for j in range(3) if self.axes[j] is not None and self.axes[j].n]
        out = {}
        for j in axes:
            c, d = self.regressor(tau, delay, j)
            out[j] = self.axes[j].fit(c, d if j in self.damped else None)
        return out

    def nll(self, tau, delay, axes):
        """Return the profile negative log-likelihood over ``axes``."""
        if tau < 0.0 or delay < 0.0 or tau > TAU_MAX or delay > DELAY_MAX:
            return math.inf
        f = self.fits(tau, delay, axes)
        return sum(0.5 * self.axes[j].n * math.log(f[j][1]) for j in axes)


def _windows(imu_t, excitation, margin):
    """Return each axis' (start, end) from the excitation's samples, or the whole flight."""
    whole = (float(imu_t[0]), float(imu_t[-1]))
    if excitation is None:
        return [whole] * 3, (True, True, True)
    t, e = excitation
    out, excited = [], []
    for j in range(3):
        on = t[np.abs(e[:, j]) > 0.0]
        excited.append(len(on) > 0)
        out.append((float(on[0]), float(on[-1]) + margin) if len(on) else (math.inf, -math.inf))
    return out, tuple(excited)


MIN_SEGMENT, SEGMENT_SAMPLES = 0.03, 8  # s, and Imu samples: the default segment


def identify(imu_t, imu_w, cmd_t, cmd_u, excitation=None, segment=None, margin=0.3,
             actuator=None, damping=False):
    """
    Identify per-axis inertia, and the motor time constant and input delay, from one flight.

    Parameters
    ----------
    imu_t : array (N,)
        Imu stamps (s; the measurement instants), any rate, increasing.
    imu_w : array (N, 3)
        Body rates (rad/s, FLU).
    cmd_t : array (M,)
        Torque command stamps (s, the same clock): each holds until the next.
    cmd_u : array (M, 3)
        Torque commands (N m).
    excitation : (array (K,), array (K, 3)), optional
        The identification signal's stamps and values (``sysid_excitation``): each axis
        is fitted over its own excitation window (plus ``margin`` s); without it, over
        the whole flight.
    segment : float, optional
        Length (s) of the segments whose start value and drift are free. Default: 30 ms
        or 8 Imu samples, the longer. Short segments keep a command's timing error (it
        acts when it arrives, a little earlier or later than its stamp says) from
        accumulating in the integrated rate: over DDS, 0.5 s segments put the inertia
        2x off, 30 ms ones within 2% (``docs/identify.md``).
    margin : float
        Seconds after an axis' last excitation sample still fitted (the response dies out).
    actuator : LinearActuator or RotorActuator, optional
        How the command becomes a moment (default: :class:`LinearActuator`).
    damping : bool
        Fit a rate damping :math:`c_i` on each axis too (``dtdo identify --damping``):
        for a vehicle whose rotor drag is large against its inertia (RotorPy's
        crazyflie: :math:`c_i/J_i` 0.3-0.5 /s). It is nearly collinear with the motor
        lag over short segments, so it costs interval width (about +-3% on the
        inertia where +-0.6% without).

    Returns
    -------
    Identification

    Raises
    ------
    IdentificationError
        Too few samples, or no axis excited enough to identify anything.

    """
    imu_t, imu_w = np.asarray(imu_t, float), np.asarray(imu_w, float).reshape(-1, 3)
    cmd_t, cmd_u = np.asarray(cmd_t, float), np.asarray(cmd_u, float).reshape(-1, 3)
    order = np.argsort(imu_t, kind='stable')
    imu_t, imu_w = imu_t[order], imu_w[order]
    good = np.all(np.isfinite(imu_w), axis=1)
    imu_t, imu_w = imu_t[good], imu_w[good]
    if len(imu_t) < MIN_ROWS or len(cmd_t) < MIN_ROWS:
        raise IdentificationError(f'identify: expected at least {MIN_ROWS} imu samples and '
                                  f'torque commands, got {len(imu_t)} and {len(cmd_t)}')
    if segment is None:
        gaps = np.diff(imu_t)
        rate = 1.0 / float(np.median(gaps[gaps > 0])) if np.any(gaps > 0) else 1000.0
        segment = max(MIN_SEGMENT, SEGMENT_SAMPLES / rate)
    o = np.argsort(cmd_t, kind='stable')
    cmd_t, cmd_u = cmd_t[o], cmd_u[o]
    windows, excited = _windows(imu_t, excitation, margin)
    prob = _Problem(imu_t, imu_w, cmd_t, cmd_u, windows, segment,
                    LinearActuator() if actuator is None else actuator)
    notes = ['' if excited[j] else 'not excited in this flight' for j in range(3)]
    usable = [j for j in range(3) if excited[j] and prob.axes[j] is not None and
              prob.axes[j].dof > 50]
    for j in range(3):
        if excited[j] and j not in usable:
            n = 0 if prob.axes[j] is None else prob.axes[j].n
            notes[j] = f'too few imu samples in its excitation window ({n})'
    if not usable:
        raise IdentificationError('identify: no axis has an excitation window with enough imu '
                                  'samples (record dtdo_controller/sysid_excitation with '
                                  'sysid.amplitude > 0)')
    # Axes whose rate answers the command at all (a t-statistic of 1/J) set (tau, delay).
    tau, delay = _search(prob, usable)
    strong = [j for j in usable if _t_stat(prob, tau, delay, j) > 10.0]
    if strong and strong != usable:
        tau, delay = _search(prob, strong)
    joint = strong or usable
    if damping:  # the same search with a damping on every axis that sets (tau, delay)
        prob.damped = set(joint)
        tau, delay = _search(prob, joint)
    fits = prob.fits(tau, delay)
    fitted = set(prob.damped)  # the damping reported; those held at c = 0 get no column
    prob.damped -= {j for j in fitted if not fits[j][3] > 0.0}
    thetas = [fits[j][0] for j in joint]
    sd, clusters = _sandwich(prob, joint, tau, delay, thetas, [fits[j][3] for j in joint])
    half = math.sqrt(CHI2)
    tau_ci = (max(0.0, tau - half * sd[0]), tau + half * sd[0])
    delay_ci = (max(0.0, delay - half * sd[1]), delay + half * sd[1])
    inertia, inertia_ci = np.full(3, math.nan), np.full((3, 2), math.nan)
    identified = [False] * 3
    rms, damping = np.full(3, math.nan), np.full(3, math.nan)
    for j in usable:
        theta, rss, sxx, gamma = fits[j]
        rms[j] = math.sqrt(rss / max(prob.axes[j].dof, 1))
        s_theta = sd[2 + joint.index(j)] if j in joint else \
            _sandwich(prob, [j], tau, delay, [theta], [gamma], fixed=True)[0][2]
        lo_hi = (theta - half * s_theta, theta + half * s_theta)
        if theta <= 0.0 or not math.isfinite(s_theta) or lo_hi[0] <= 0.0:
            notes[j] = (f'the rate does not answer the torque (1/J = {theta:.3g}): excitation '
                        'too small or the wrong sign; raise sysid.amplitude or sysid.duration')
            continue
        j_hat, j_lo, j_hi = 1.0 / theta, 1.0 / lo_hi[1], 1.0 / lo_hi[0]
        if (j_hi - j_lo) / (2.0 * j_hat) > MAX_RELATIVE_CI:
            notes[j] = (f'excitation too small: inertia {j_hat:.3g} in [{j_lo:.3g}, {j_hi:.3g}] '
                        f'kg m^2 (over +-{100 * MAX_RELATIVE_CI:g}%); raise sysid.amplitude or '
                        'sysid.duration')
            continue
        inertia[j], inertia_ci[j], identified[j] = j_hat, (j_lo, j_hi), True
        if j in fitted:
            damping[j] = gamma * j_hat * j_hat  # gamma = c / J^2 (0: held at the bound)
    if not any(identified):
        raise IdentificationError('identify: no axis identified: ' + '; '.join(
            f'{AXES[j]}: {notes[j]}' for j in range(3) if notes[j]))
    gaps = np.diff(imu_t)
    return Identification(inertia, inertia_ci, tau, tuple(tau_ci), delay, tuple(delay_ci),
                          tuple(identified), tuple(notes),
                          np.array([0 if a is None else a.n for a in prob.axes]), rms,
                          float(1.0 / np.median(gaps[gaps > 0])), damping,
                          {'damped': sorted(AXES[j] for j in fitted),
                           'damping_at_zero': [AXES[j] for j in sorted(fitted - prob.damped)],
                           'segments': [0 if a is None else a.segments for a in prob.axes],
                           'clusters': clusters})


def _t_stat(prob, tau, delay, j):
    theta, rss, sxx, _ = prob.fits(tau, delay, (j,))[j]
    dof = max(prob.axes[j].dof, 1)
    return abs(theta) * math.sqrt(sxx) / math.sqrt(rss / dof) if rss > 0 and sxx > 0 else 0.0


def _search(prob, axes):
    """Return (tau, delay) at the likelihood's minimum: a grid, then Nelder-Mead."""
    best = (math.inf, 0.0, 0.0)
    for tau in np.linspace(0.0, TAU_MAX, 26):
        for d in np.linspace(0.0, DELAY_MAX, 31):
            v = prob.nll(tau, d, axes)
            if v < best[0]:
                best = (v, tau, d)
    _, tau0, d0 = best
    res = optimize.minimize(lambda p: prob.nll(p[0], p[1], axes), [tau0, d0],
                            method='Nelder-Mead',
                            options={'xatol': 1e-6, 'fatol': 1e-7, 'initial_simplex':
                                     [[tau0, d0], [tau0 + 5e-3, d0], [tau0, d0 + 1e-3]]})
    tau, d = (float(v) for v in res.x) if res.fun <= best[0] else (tau0, d0)
    return max(tau, 0.0), max(d, 0.0)


def _sandwich(prob, axes, tau, delay, thetas, gammas, fixed=False):
    """
    Return the standard errors of (tau, delay, 1/J per axis), robust over segments.

    The cluster-robust (sandwich) covariance :math:`H^{-1} M H^{-1}` of the least
    squares at the minimum, with each axis' segment a cluster: :math:`H` from the
    residuals' Jacobian (Gauss-Newton), :math:`M` the sum over clusters of the
    outer products of their score. A model error (the rotors' thrust, square in
    their speed, near saturation; unmodelled modes) correlates the residuals
    within a segment and makes them larger than the noise; the intervals widen
    with it instead of claiming the white-noise precision. With ``fixed``, only
    1/J and gamma of the one axis given (tau and delay held). The parameters are
    ordered (tau, delay, 1/J per axis, gamma per axis). Also returns the cluster count.
    """
    m = len(axes)
    p0 = np.array([tau, delay, *thetas, *gammas], float)
    p0[0], p0[1] = max(p0[0], 2e-4), max(p0[1], 5e-5)  # differences inside the box

    def residual(j, th, ga, tau_, delay_):
        ax = prob.axes[j]
        x, z = (ax._detrend(v) for v in prob.regressor(tau_, delay_, j))
        return ax.yr - th * x + ga * z, x, z

    res, xr, zr = {}, {}, {}
    gammas = [ga if j in prob.damped else 0.0 for j, ga in zip(axes, p0[2 + m:])]
    for j, th, ga in zip(axes, p0[2:2 + m], gammas):
        res[j], xr[j], zr[j] = residual(j, th, ga, p0[0], p0[1])
    sigma2 = {j: float(res[j] @ res[j]) / max(prob.axes[j].dof, 1) for j in axes}
    n = len(p0)
    jac = {j: np.zeros((prob.axes[j].n, n)) for j in axes}
    for i, j in enumerate(axes):  # d r / d(1/J): minus C; d r / d(gamma): D
        jac[j][:, 2 + i] = -xr[j]
        jac[j][:, 2 + m + i] = zr[j] if j in prob.damped else 0.0
    if not fixed:
        for i, h in ((0, 2e-4), (1, 5e-5)):
            for j, th, ga in zip(axes, p0[2:2 + m], gammas):
                a, b = p0[:2].copy(), p0[:2].copy()
                a[i] += h
                b[i] -= h
                ra = residual(j, th, ga, *a)[0]
                rb = residual(j, th, ga, *b)[0]
                jac[j][:, i] = (ra - rb) / (2.0 * h)
    keep = [c for c in range(0 if not fixed else 2, n)  # no column for an undamped gamma
            if c < 2 + m or axes[c - 2 - m] in prob.damped]
    hess = np.zeros((len(keep), len(keep)))
    meat = np.zeros_like(hess)
    clusters = 0
    for j in axes:
        jj = jac[j][:, keep]
        hess += jj.T @ jj / sigma2[j]
        ax = prob.axes[j]
        score = np.column_stack([np.bincount(ax.seg, weights=res[j] * jj[:, c],
                                             minlength=ax.segments) for c in range(jj.shape[1])])
        meat += score.T @ score / sigma2[j] ** 2
        clusters += ax.segments
    sd = np.full(n, math.inf)
    try:
        hinv = np.linalg.inv(hess)
    except np.linalg.LinAlgError:
        return sd, clusters
    cov = hinv @ meat @ hinv * clusters / max(clusters - 1, 1)
    var = np.diag(cov)
    sd[keep] = np.where(var > 0, np.sqrt(np.abs(var)), math.inf)
    return sd, clusters


__all__ = ['AXES', 'Identification', 'KEYS', 'LinearActuator', 'RotorActuator', 'identify']
