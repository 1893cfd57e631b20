r"""
Gains from the vehicle's physics: the most robust DTDO design over what is not known.

Nobody hands a user tuned gains for a new vehicle; they know its inertia, arm,
motor time constant, perhaps its mass and rotor constants. :func:`design`
chooses the law's poles (:math:`a_1 = \zeta`), the fraction of the motor lag the
law inverts and the observer's Q-filter bandwidth by the sampled-data analysis
(:mod:`~dtdo_attitude.analysis.stability`), which reads the real controller:
the candidate whose largest spectral radius over the uncertainty box is the
smallest wins,

.. math::

    \min_{p,\ \kappa,\ f_q}\ \max_{\delta,\ r_\tau,\ r_J,\ a}
    \rho\big(p, \kappa, f_q;\ \delta, r_\tau, r_J, a\big)

with the true input delay :math:`\delta` (beyond the model's), the motor-lag
ratio :math:`r_\tau` and the inertia ratio :math:`r_J` (true / model) at the
ends of their ranges, and the measurement's age :math:`a` (how much older than
its tick the newest Imu sample is) at 0 and one period. Ties (within
:data:`TIE`) go to the faster nominal loop. The command limit follows from the
rotor constants where they are given (the moment each axis can add around
hover, :meth:`~dtdo_attitude.core.airframe.Airframe.moment_limits`).

The same design runs in the node at configure and on every model change
(``gains: auto``), and prints with ``dtdo design``; it is cached, so replay and
the live parameter check find it again for free.
"""

import functools
import math
from dataclasses import dataclass, replace

import numpy as np

from ..core.controller import DtdoGains
from ..core.model import QuadModel
from .stability import closed_loop_matrix, fault_response

POLES = (-0.5, -0.6, -0.7, -0.75, -0.8, -0.85, -0.9, -0.93, -0.95)
LAG_FRACTIONS = (0.3, 0.5, 0.7, 1.0)
# Hz. 3 Hz since 2026-12-24: for the crazyflie with its model's motor constant 2x, 4 Hz is
# 0.990 in the box and 2 Hz left the fault's estimate slow (3.8x the matched figure); 3 Hz
# is as robust as 2 (0.970) and flies 2.3x. A finer grid (6 and 12 Hz too) picked
# a1 = -0.9 at 6 Hz there, which the fault cost ranks first and which flies 4x: the cost is
# a unit fault step without the reference, and does not rank every pair as flights do.
BANDWIDTHS = (0.0, 2.0, 3.0, 4.0, 8.0, 16.0)
TIE = 0.005                         # spectral radius: designs this close are equally robust
# Spectral radius a robust design stays below on every plant of its box. 0.975 since
# 2026-12-24 (0.98 before): with 3 Hz in the grid, px4_sih's design went to a1 = -0.8 at
# 3 Hz (0.977), which a 50 Hz Imu in bursts of 5, outside the box, took to 1e-2 rad
# (-0.85 at 4 Hz, the design at 0.975: 1.4e-3).
LIMIT = 0.975


@dataclass(frozen=True)
class Box:
    """The uncertainty a design must be robust to (ends of each range)."""

    delay: tuple = (0.0, 0.6)            # the true input delay (units of T0; the model's is
    #                                      compensated, the difference is not)
    lag_ratio: tuple = (0.5, 2.0)        # true / model motor time constant
    inertia_ratio: tuple = (0.67, 1.5)   # true / model inertia
    age: tuple = (0.0, 1.0)              # measurement age at the tick (units of T0)


@dataclass(frozen=True)
class Design:
    """
    The chosen gains and how robust they are.

    Attributes
    ----------
    gains : DtdoGains
        a1 = zeta, lag_compensation, observer bandwidth, command limit.
    worst_radius : float
        Largest spectral radius over the box (< 1: stable everywhere in it).
    nominal_radius : float
        On the model itself (no delay beyond the model's, fresh measurements).
    worst_case : str
        Where in the box the worst radius is.
    candidates : int
        Designs compared.
    joint_radius, joint_case : float, str
        The same over the joint corners of the box (every uncertainty at its
        worst at once), reported, not designed for.

    """

    gains: DtdoGains
    worst_radius: float
    nominal_radius: float
    worst_case: str
    candidates: int
    box: Box = Box()
    joint_radius: float = math.nan
    joint_case: str = ''

    @property
    def robust(self):
        """Tell whether the design is stable over the whole box."""
        return self.worst_radius < 1.0

    def summary(self):
        """Return one line naming the design and its margins."""
        g = self.gains
        return (f'a1 = zeta = {g.a1[0]:g}, lag_compensation {g.lag_compensation:g}, '
                f'observer.bandwidth {g.observer_bandwidth:g} Hz, command_limit '
                f'{[round(v, 6) for v in g.command_limit]}: spectral radius '
                f'{self.nominal_radius:.3f} on the model, worst {self.worst_radius:.3f} '
                f'({self.worst_case}) over delay {list(self.box.delay)} T0, motor lag '
                f'x{list(self.box.lag_ratio)}, inertia x{list(self.box.inertia_ratio)}, '
                f'measurement age {list(self.box.age)} T0')


def _axes(model):
    """Return the axes whose loops differ (roll and pitch alike when Ixx = Iyy)."""
    return (0, 2) if model.ixx == model.iyy else (0, 1, 2)


def _radius(model, gains, axes, delay, inertia, tau, age):
    return max(float(np.max(np.abs(np.linalg.eigvals(
        closed_loop_matrix(model, gains, j, 'zoh', delay, inertia, tau, age))))) for j in axes)


def corners(model, box=Box()):
    """
    Yield the plants a design must be stable on: ``(delay, inertia, motor lag, age)``.

    The timing envelope jointly (each end of the delay and of the measurement age,
    all four combinations: they come together on a real link), each with the
    model exact and with one physical constant off, at either end of its range
    (a wrong motor constant, a heavier or lighter vehicle). The joint corners of
    everything at once are reported by :func:`evaluate` with ``joint=True``: no
    fast design survives them on a lagging airframe, and the slow one that does
    tracks several times worse.
    """
    tau = model.motor_time_constant
    physics = [(1.0, tau)] + [(1.0, tau * r) for r in box.lag_ratio if tau > 0.0] + \
        [(r, tau) for r in box.inertia_ratio]
    timing = [(0.0, 0.0)] + [(d, a) for d in box.delay for a in box.age if (d, a) != (0.0, 0.0)]
    for inertia, lag in physics:
        for delay, age in timing:
            yield delay, inertia, lag, age


def joint_corners(model, box=Box()):
    """Yield every joint corner of the box (each range at one end, all at once)."""
    tau = model.motor_time_constant
    lags = [tau * r for r in box.lag_ratio] if tau > 0.0 else [0.0]
    for delay in box.delay:
        for inertia in box.inertia_ratio:
            for lag in lags:
                for age in box.age:
                    yield delay, inertia, lag, age


def evaluate(model, gains, box=Box(), joint=False, stop=math.inf):
    """
    Return ``(worst radius, where, nominal radius)`` of ``gains`` on the box's plants.

    :func:`corners` (or every joint corner with ``joint``); the evaluation stops
    early once the worst passes ``stop`` (a design search needs no more).
    """
    axes = _axes(model)
    worst, where = -1.0, ''
    nominal = None
    for delay, inertia, lag, age in (joint_corners if joint else corners)(model, box):
        r = _radius(model, gains, axes, delay, inertia, lag, age)
        if nominal is None and not joint:
            nominal = r
        if r > worst:
            worst, where = r, (f'delay {delay:g} T0, inertia x{inertia:g}, motor time constant '
                               f'{lag:g} s, measurement age {age:g} T0')
        if worst > stop:
            break
    if nominal is None:
        nominal = _radius(model, gains, axes, 0.0, 1.0, model.motor_time_constant, 0.0)
    return worst, where, nominal


@functools.lru_cache(maxsize=32)
def design(model: QuadModel, command_limit=(0.0, 0.0, 0.0), box=Box(), use_observer=True,
           observer_order=1, estimator_gains=(1.0, 1.0)):
    """
    Return the :class:`Design` for ``model`` (its inertia, arm, lag, delay and T0).

    ``command_limit`` (control units, 0 = none) is the vehicle's authority; the
    law's ``zoh`` discretization is always used (the sampled physical plant).
    ``observer_order`` is the Q-filter's type the design searches the bandwidth of
    (the user's ``observer.order``: it is not designed), and ``estimator_gains``
    the user's ``estimator.angle_gain`` and ``estimator.rate_gain`` (below 1 the
    search leaves out the unfiltered estimate, which they need a Q-filter for).
    """
    blend = tuple(float(k) for k in estimator_gains)
    bandwidths = BANDWIDTHS if blend == (1.0, 1.0) else tuple(b for b in BANDWIDTHS if b > 0.0)
    base = DtdoGains(discretization='zoh', command_limit=tuple(command_limit),
                     use_observer=use_observer, observer_order=observer_order,
                     observer_bandwidth=bandwidths[0], angle_gain=blend[0], rate_gain=blend[1])
    fractions = LAG_FRACTIONS if model.motor_time_constant > 0.0 else (1.0,)
    scored = {}

    def score(i, j, k):  # indices into POLES, bandwidths, fractions
        key = (i, j, k)
        if key not in scored:
            p, bw, kappa = POLES[i], bandwidths[j], fractions[k]
            g = replace(base, a1=(p,) * 3, zeta=(p,) * 3, lag_compensation=kappa,
                        observer_bandwidth=bw)
            worst, where, nominal = evaluate(model, g, box, stop=LIMIT)
            cost = fault_response(model, g) if worst <= LIMIT else math.inf
            scored[key] = (worst, cost, nominal, where, g)
        return scored[key]

    def rank(key):  # the robust one a fault costs least; else the most robust
        worst, cost, *_ = scored[key]
        return (0, cost) if worst <= LIMIT else (1, worst)

    # A coarse grid, then the neighbours of the best until none is better (the scores are
    # smooth in each gain): a few dozen analyses instead of every candidate.
    step = 1 if len(fractions) == 1 else 2  # instant actuators: every candidate is cheap
    grid = [(i, j, k) for i in range(0, len(POLES), step)
            for j in range(0, len(bandwidths), step) for k in range(0, len(fractions), 2)]
    for key in grid:
        score(*key)
    best = min(scored, key=rank)
    while True:
        i, j, k = best
        for di, dj, dk in ((a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)):
            n = (i + di, j + dj, k + dk)
            if 0 <= n[0] < len(POLES) and 0 <= n[1] < len(bandwidths) and \
                    0 <= n[2] < len(fractions):
                score(*n)
        nxt = min(scored, key=rank)
        if nxt == best:
            break
        best = nxt
    worst, _, nominal, where, gains = scored[best]
    if worst > LIMIT:  # none robust: among the most robust, the fastest
        # The search stopped each evaluation at the first plant past LIMIT: a lower bound.
        full = [(*evaluate(model, s[4], box), s[4]) for s in scored.values()]
        floor = min(f[0] for f in full)
        worst, where, nominal, gains = min((f for f in full if f[0] <= floor + TIE),
                                           key=lambda f: f[2])
    joint = evaluate(model, gains, box, joint=True)
    return Design(gains, worst, nominal, where, len(scored), box, joint[0], joint[1])


def command_limit_of(airframe, model):
    """Return the per-axis limit in control units (l U1, l U2, U3 = the moments) of an airframe."""
    moments = airframe.moment_limits()
    return model.command_from_torque(moments)


def describe(d):
    """Return the design's margins as a dict (``dtdo design --json``)."""
    g = d.gains
    return {'a1': list(g.a1), 'zeta': list(g.zeta), 'lag_compensation': g.lag_compensation,
            'observer.bandwidth': g.observer_bandwidth, 'command_limit': list(g.command_limit),
            'nominal_spectral_radius': d.nominal_radius, 'worst_spectral_radius': d.worst_radius,
            'worst_case': d.worst_case, 'robust': d.robust, 'candidates': d.candidates,
            'box': {'delay': list(d.box.delay), 'lag_ratio': list(d.box.lag_ratio),
                    'inertia_ratio': list(d.box.inertia_ratio), 'age': list(d.box.age)}}


__all__ = ['BANDWIDTHS', 'Box', 'Design', 'LAG_FRACTIONS', 'POLES', 'TIE', 'command_limit_of',
           'describe', 'design', 'evaluate']
