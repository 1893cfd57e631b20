r"""
Linear stability of the sampled closed loop: spectral radius and delay margin.

Per axis, around zero rates (where :math:`F` vanishes to first order) and a
zero reference, the closed loop is linear in

.. math:: s(k) = (x_1, x_2, M_1, M_2, U(k-1), \dots, U(k-d-1))

where :math:`M_1, M_2` are the observer memory (see
:attr:`DisturbanceObserver.memory`), joined with a model motor lag by the
actuator estimate :math:`\hat x_3` and with an observer bandwidth by the
Q-filter states :math:`\bar D_1, \bar D_2`, and the :math:`U` buffer models an input
delay :math:`\tau = (d + f) T_0`, :math:`0 \le f < 1`: over each period the
plant sees :math:`U(k-d-1)` for :math:`f T_0`, then :math:`U(k-d)`.

The controller's row is not derived by hand: it is read off the real
:class:`~dtdo_attitude.controller.DtdoController` by probing it with unit
states (the law is linear there), so the analysis cannot drift from the code.
The plant is the paper's Euler model or the exact zero-order-hold sampling
of :math:`\ddot x = \beta U` (:func:`scipy.signal.cont2discrete`).
"""

import functools
import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.signal import cont2discrete

from ..core.controller import DtdoController, DtdoGains, _q_output
from ..core.model import QuadModel
from ..core.types import ZERO3, ReferencePreview
from ..core.validation import choice, positive

PLANT_SAMPLINGS = ('euler', 'zoh')
_HOLD0 = ReferencePreview((ZERO3, ZERO3, ZERO3))


@dataclass(frozen=True)
class StabilityReport:
    """
    Result of :func:`analyze`.

    Attributes
    ----------
    spectral_radius : float
        Largest eigenvalue modulus over the three axes (< 1 is stable).
    per_axis : tuple of float
        Spectral radius of each axis.
    delay_fraction : float
        Input delay analysed, in units of T0.

    """

    spectral_radius: float
    per_axis: tuple
    delay_fraction: float

    @property
    def stable(self):
        """Tell whether the spectral radius is below one."""
        return self.spectral_radius < 1.0


def _commands(t0_ns, lead_ns):
    """How many past commands a tick reads: the one in force at the last measurement, and later."""
    return 1 if lead_ns <= 0 else 1 + -(-lead_ns // t0_ns)


def _controller_slots(model, gains, t0_ns, lead_ns=0):
    """
    Name the controller's linear state: the measurement, then its memory.

    ``x1, x2`` the measurement of tick k; ``x1p, x2p`` the previous one (the
    observer's memory); ``u1, u2, ...`` the commands of ticks k-1, k-2, ... it
    still reads (more when the measurement is older than its tick or the model
    has an input delay: ``lead_ns`` > 0); ``x3`` the actuator state at the start
    of the oldest of those, with a model motor lag; ``f1, f2`` the Q-filter
    states, with an observer bandwidth (and ``g1, g2`` the second low-pass of an
    ``observer_order`` 2).
    """
    slots = ['x1', 'x2', 'x1p', 'x2p']
    slots += [f'u{i}' for i in range(1, _commands(t0_ns, lead_ns) + 1)]
    if model.motor_time_constant > 0.0:
        slots.append('x3')
    if gains.observer_bandwidth > 0.0:
        slots += ['f1', 'f2'] + (['g1', 'g2'] if gains.observer_order == 2 else [])
    return slots


def _probe(ctrl, values, axis, age_ns=0):
    """
    Put the controller in the memory state ``values`` (one axis); measure at T0, tick later.

    The previous measurement is at 0 and its tick at ``age_ns``; this one is at
    T0 and its tick at T0 + ``age_ns``. Each command acts from its tick plus the
    model's input delay (the lead): command ``u{i}`` from ``lead - (i - 1) T0``.
    """
    t0_ns = ctrl.period_ns
    lead = ctrl._delay_ns + age_ns  # from a measurement to its command acting
    n = _commands(t0_ns, lead)

    def vec(name):
        v = [0.0, 0.0, 0.0]
        v[axis] = values.get(name, 0.0)
        return tuple(v)

    ctrl.reset()
    ctrl.observer.update(0, vec('x1p'), vec('x2p'), ctrl.timeline)
    tl = ctrl.timeline
    tl._starts, tl._commands, tl._lagged = [], [], []
    for i in range(n, 0, -1):  # the oldest first; its lag state is the slot's
        start = lead - (i - 1) * t0_ns if lead else 0
        x3 = vec('x3') if i == n else tl.lagged(start)
        tl._starts.append(start)
        tl._commands.append(vec(f'u{i}'))
        tl._lagged.append(x3)
    ctrl._tick = age_ns
    ctrl._filtered = (vec('f1'), vec('f2')) + \
        ((vec('g1'), vec('g2')) if ctrl.gains.observer_order == 2 else ())
    if ctrl.gains.observer_bandwidth > 0.0:  # what the last tick flew (a blend predicts with it)
        ctrl.estimate = _q_output(ctrl._filtered)
    ctrl.measure(t0_ns, vec('x1'), vec('x2'))
    return ctrl.command(t0_ns + age_ns, _HOLD0), n


def _memory(slots):
    """Return the controller's own memory slots (the commands are the loop's input buffer)."""
    return [s for s in slots[2:] if not (s[0] == 'u' and s[1:].isdigit())]


@functools.lru_cache(maxsize=128)
def _controller_rows(model, gains, axis, age_ns=0):
    """
    Read the linear law of one axis off the real controller (measurements ``age_ns`` old).

    Returns ``(slots, rows)``: ``rows['u']`` and one row per memory slot (the
    values those slots hold at the next tick), each over ``slots``.

    The rows depend on the controller alone, not on the plant, its delay or
    its mismatch, so they are cached (read-only arrays): a live parameter
    check analyses one controller on up to five plants, and probing it was
    three quarters of the check's time.
    """
    # Linear: probe without the saturation (unit states would hit a small command limit, or
    # the rotors' joint one).
    ctrl = DtdoController(replace(model, rotors=None), replace(gains, command_limit=ZERO3))
    slots = _controller_slots(model, gains, ctrl.period_ns, ctrl._delay_ns + age_ns)
    rows = {name: [] for name in ['u', *_memory(slots)]}
    for probe in slots:
        u, n = _probe(ctrl, {probe: 1.0}, axis, age_ns)
        tl = ctrl.timeline
        after = {'u': u, 'x1p': ctrl.observer.last[1], 'x2p': ctrl.observer.last[2],
                 # the lag state at the start of the oldest segment the next tick reads
                 'x3': tl._lagged[-n],
                 **dict(zip(('f1', 'f2', 'g1', 'g2'), ctrl._filtered or (ZERO3,) * 4))}
        for name, row in rows.items():
            row.append(after[name][axis])
    out = {k: np.array(v) for k, v in rows.items()}
    for row in out.values():
        row.setflags(write=False)
    return tuple(slots), out


@functools.lru_cache(maxsize=512)
def _plant_split(t0, beta, fraction, sampling, tau=0.0):
    """
    Return (Phi, G_new, G_old) for one period with the input switching at f*T0.

    The plant is the double integrator x1' = x2, x2' = beta u, or with a
    motor lag ``tau`` > 0 the chain x2' = beta x3, x3' = (u - x3)/tau.
    """
    if sampling == 'euler' and tau == 0.0:
        phi = np.array([[1.0, t0], [0.0, 1.0]])
        return (phi, np.array([0.0, t0 * beta * (1.0 - fraction)]),
                np.array([0.0, t0 * beta * fraction]))
    if tau == 0.0:
        a = np.array([[0.0, 1.0], [0.0, 0.0]])
        b = np.array([[0.0], [beta]])
    else:
        a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, beta], [0.0, 0.0, -1.0 / tau]])
        b = np.array([[0.0], [0.0], [1.0 / tau]])
    size = a.shape[0]
    c, d = np.eye(size), np.zeros((size, 1))

    def zoh(dt):
        if dt <= 0.0:
            return np.eye(size), np.zeros(size)
        phi, gam, *_ = cont2discrete((a, b, c, d), dt, method='zoh')
        return phi, gam.ravel()

    phi_old, g_old = zoh(fraction * t0)
    phi_new, g_new = zoh((1.0 - fraction) * t0)
    out = (phi_new @ phi_old, g_new, phi_new @ g_old)
    for a in out:
        a.setflags(write=False)  # cached: shared by every analysis of this plant
    return out


def _assemble(model, gains, axis, plant_sampling, delay_fraction, plant_inertia_scale,
              plant_motor_time_constant, measurement_age=0.0):
    """
    Return the closed-loop matrix and the plant's own transition (for the noise input).

    The state is sampled at the measurement instants: a measurement ``measurement_age``
    (units of T0) before its tick makes the plant see the command that much later, on
    top of the true input delay.
    """
    choice('plant_sampling', plant_sampling, PLANT_SAMPLINGS)
    age = positive('measurement_age', measurement_age, allow_zero=True)
    delay = positive('input_delay', delay_fraction, allow_zero=True) + age
    scale = positive('plant_inertia_scale', plant_inertia_scale)
    tau = model.motor_time_constant if plant_motor_time_constant is None else \
        positive('plant_motor_time_constant', plant_motor_time_constant, allow_zero=True)
    t0 = model.sample_period
    d = int(math.floor(delay + 1e-12))
    frac = max(0.0, delay - d)
    slots, rows = _controller_rows(model, gains, axis,
                                   int(round(age * model.sample_period * 1e9)))
    phi, g_new, g_old = _plant_split(t0, model.beta[axis] / scale, frac, plant_sampling, tau)
    npl = phi.shape[0]                       # plant states: x1, x2 (and x3 with a lag)
    # Full state: the plant's, then the controller's memory, then the input buffer u(k-1)...
    memory = _memory(slots)
    index = {'x1': 0, 'x2': 1}
    index.update({name: npl + i for i, name in enumerate(memory)})
    i_buf = npl + len(memory)
    commands = [s for s in slots if s not in memory and s not in ('x1', 'x2')]
    index.update({name: i_buf + i for i, name in enumerate(commands)})  # u1 = u(k-1) ...
    nb = max(d + 1, len(commands))
    n = i_buf + nb

    def row(k):
        # A controller row over its slots as a row over the full state.
        out = np.zeros(n)
        for name, value in zip(slots, k):
            out[index[name]] = value
        return out

    m = np.zeros((n, n))
    u_row = row(rows['u'])
    # Input acting now: u(k-d) (new part) and u(k-d-1) (old part); the buffer holds u(k-1..).
    new_row = u_row if d == 0 else np.eye(n)[i_buf + d - 1]
    old_row = np.eye(n)[i_buf + d]
    m[0:npl, 0:npl] = phi
    m[0:npl, :] += np.outer(g_new, new_row) + np.outer(g_old, old_row)
    for name in memory:
        m[index[name]] = row(rows[name])
    m[i_buf] = u_row
    for i in range(1, nb):
        m[i_buf + i, i_buf + i - 1] = 1.0
    return m, phi


def closed_loop_matrix(model: QuadModel, gains: DtdoGains, axis: int = 0,
                       plant_sampling: str = 'zoh', delay_fraction: float = 0.0,
                       plant_inertia_scale: float = 1.0, plant_motor_time_constant=None,
                       measurement_age: float = 0.0):
    """
    Return the per-axis closed-loop transition matrix.

    Parameters
    ----------
    model, gains
        The controller's model and gains (saturation is ignored: linear).
    axis : int
        0 roll, 1 pitch, 2 yaw.
    plant_sampling : str
        ``euler`` (the paper's model) or ``zoh`` (the sampled continuous plant).
    delay_fraction : float
        Input delay in units of T0 (>= 0).
    plant_inertia_scale : float
        True inertia / model inertia (1 = no mismatch).
    plant_motor_time_constant : float, optional
        The true actuator lag (s); default the model's ``motor_time_constant``.
    measurement_age : float
        How much older than its tick the measurement is (units of T0).

    """
    return _assemble(model, gains, axis, plant_sampling, delay_fraction, plant_inertia_scale,
                     plant_motor_time_constant, measurement_age)[0]


def _measurement_input(model, gains, axis, plant_sampling, delay_fraction, scale):
    """
    Return (M, B): B maps measurement noise (angle, rate) into the state.

    Columns 0, 1 of M are the plant's own transition plus what the controller
    does with the measured x1, x2; noise on the measurement excites the second
    part only.
    """
    m, phi = _assemble(model, gains, axis, plant_sampling, delay_fraction, scale, None)
    b = m[:, 0:2].copy()
    b[0:phi.shape[0], :] -= phi[:, 0:2]
    return m, b


def noise_gain(model: QuadModel, gains: DtdoGains, plant_sampling: str = 'zoh',
               delay_fraction: float = 0.0, plant_inertia_scale: float = 1.0):
    """
    Steady-state RMS of the true attitude per unit white measurement noise.

    Returns ``(angle_gain, rate_gain)``, the worst axis of each: rad of true
    attitude RMS per rad of attitude-noise std, and per rad/s of rate-noise
    std. Infinite for an unstable loop.
    """
    from scipy.linalg import solve_discrete_lyapunov

    out = []
    for j in range(3):
        m, b = _measurement_input(model, gains, j, plant_sampling, delay_fraction,
                                  plant_inertia_scale)
        if np.max(np.abs(np.linalg.eigvals(m))) >= 1.0:
            return math.inf, math.inf
        gains_j = []
        for col in range(2):
            p = solve_discrete_lyapunov(m, np.outer(b[:, col], b[:, col]), method='bilinear')
            gains_j.append(math.sqrt(max(p[0, 0], 0.0)))
        out.append(gains_j)
    return max(g[0] for g in out), max(g[1] for g in out)


def fault_response(model: QuadModel, gains: DtdoGains, steps: int = 400,
                   plant_sampling: str = 'zoh'):
    r"""
    Return how much attitude error a unit step of additive fault costs, worst axis (rad·√s).

    The linear loop on its own model, :math:`s(k+1) = M s(k) + b\,\mu` with
    :math:`\mu` = 1 control unit from k = 0 (``b`` its effect on the plant over a
    period): :math:`\sqrt{T_0 \sum_k x_1(k)^2}` over ``steps`` periods. The DTDO
    rejects a constant fault; this measures how fast (a slower Q-filter costs
    more), where the spectral radius only gives the slowest pole.
    """
    worst = 0.0
    for j in range(3):
        m, _ = _assemble(model, gains, j, plant_sampling, 0.0, 1.0, None)
        _, g_new, g_old = _plant_split(model.sample_period, model.beta[j], 0.0, plant_sampling,
                                       model.motor_time_constant)
        b = np.zeros(m.shape[0])
        b[:len(g_new)] = g_new + g_old
        x, total = np.zeros(m.shape[0]), 0.0
        for _ in range(steps):
            x = m @ x + b
            total += x[0] * x[0]
        worst = max(worst, math.sqrt(total * model.sample_period))
    return worst


def analyze(model: QuadModel, gains: DtdoGains, plant_sampling: str = 'zoh',
            delay_fraction: float = 0.0, plant_inertia_scale: float = 1.0,
            plant_motor_time_constant=None, measurement_age: float = 0.0) -> StabilityReport:
    """
    Return the spectral radius of the closed loop, per axis and overall.

    ``delay_fraction`` is the true input delay the model does not know (units of
    T0); ``measurement_age`` how much older than its tick a measurement is (T0):
    the loop predicts across it with its model.
    """
    radii = tuple(float(np.max(np.abs(np.linalg.eigvals(
        closed_loop_matrix(model, gains, j, plant_sampling, delay_fraction,
                           plant_inertia_scale, plant_motor_time_constant,
                           measurement_age)))))
                  for j in range(3))
    return StabilityReport(max(radii), radii, float(delay_fraction))


def delay_margin(model: QuadModel, gains: DtdoGains, plant_sampling: str = 'zoh',
                 max_fraction: float = 3.0, resolution: float = 1e-3) -> float:
    """
    Return the smallest input delay (units of T0) that destabilizes the loop.

    Returns 0.0 if the loop is unstable without delay and ``math.inf`` if no
    delay up to ``max_fraction`` destabilizes it. The scan steps by 0.02 T0
    and then bisects to ``resolution``.
    """
    def unstable(f):
        return analyze(model, gains, plant_sampling, f).spectral_radius >= 1.0

    if unstable(0.0):
        return 0.0
    lo = 0.0
    for f in np.arange(0.02, max_fraction + 1e-9, 0.02):
        if unstable(float(f)):
            hi = float(f)
            while hi - lo > resolution:
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
            return 0.5 * (lo + hi)
        lo = float(f)
    return math.inf


def lag_ratio_margin(model: QuadModel, gains: DtdoGains, plant_sampling: str = 'zoh',
                     delay_fraction: float = 0.0, span: float = 20.0, resolution: float = 1e-3):
    """
    Return ``(low, high)``: the range of true/model motor time constant that stays stable.

    The ratio is scanned from 1 down to ``1/span`` and up to ``span`` (log steps,
    then bisection to ``resolution`` in log ratio). ``(nan, nan)`` without a
    model lag or if the matched loop is unstable; a bound that is never
    reached is returned as 0 or ``inf``.
    """
    tau = model.motor_time_constant
    if tau == 0.0:
        return math.nan, math.nan

    def stable(r):
        return analyze(model, gains, plant_sampling, delay_fraction,
                       plant_motor_time_constant=tau * r).spectral_radius < 1.0

    if not stable(1.0):
        return math.nan, math.nan
    out = []
    for direction in (-1.0, 1.0):
        lo, edge = 0.0, None
        for x in np.linspace(0.05, math.log(span), 40):
            if not stable(math.exp(direction * x)):
                edge = x
                break
            lo = x
        if edge is None:
            out.append(0.0 if direction < 0 else math.inf)
            continue
        hi = edge
        while hi - lo > resolution:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if not stable(math.exp(direction * mid)) else (mid, hi)
        out.append(math.exp(direction * 0.5 * (lo + hi)))
    return out[0], out[1]
