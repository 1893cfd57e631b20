r"""
The paper's discrete-time disturbance observer (DTDO), on time-stamped measurements.

The paper's observer (Table 2), for measurements one period apart:

.. math::

    \hat\eta_1(k+1) = -\rho\,(T_0 X_2(k) + X_1(k)), \qquad
    \hat D_1(k) = \hat\eta_1(k)/\rho + X_1(k)

    \hat\eta_2(k+1) = -\rho_2\,(T_0 F(k) + X_2(k) + T_0 \beta U(k)), \qquad
    \hat D_2(k) = \hat\eta_2(k)/\rho_2 + X_2(k)

Substituting the update into the estimate gives
:math:`\hat D(k) = X(k) - M(k)` with the memory :math:`M(k) = -\hat\eta(k)/\rho`,
the model's one-step prediction of sample k from sample k-1: the observer is
an exact one-step-delayed reconstruction and :math:`\rho, \rho_2` cancel. They
are kept because the paper has them, not because they tune anything.

A live loop measures at the Imu's instants, not at its ticks, so here the
memory is the model's prediction over the *true* interval :math:`H` between
two measurements, with the input the vehicle felt over exactly that interval
(:class:`~dtdo_attitude.core.timeline.InputTimeline`):

.. math::

    M_2 = X_2^- + H\,(F(X_2^-) + \beta \bar U), \qquad
    M_1 = X_1^- + H X_2^- \;\big(+\, \beta \textstyle\iint x_3 + \tfrac{H^2}{2} F\
          \text{for}\ \texttt{zoh}\big)

(:func:`propagate`; longer intervals in steps of at most :math:`T_0`), and the
estimates are returned per period :math:`T_0`, in the coordinates the law runs
in, so that timing is never read as a disturbance:

.. math::

    \hat D_2 = \tfrac{T_0}{H}\,(X_2 - M_2), \qquad
    \hat D_1 = \tfrac{T_0}{H}\,(X_1 - M_1) \;\big(-\, \tfrac{H}{2}\hat D_2\
               \text{for}\ \texttt{zoh}\big)

With :math:`H = T_0` this is the paper's observer exactly (``euler``), or the
paper's observer on :math:`z_1 = X_1 - \tfrac{T_0}{2} X_2` (``zoh``). Values
are numpy arrays of shape (3,) or (runs, 3).

References
----------
Paper, "Design of the Discrete-Time Disturbance Observer", Table 2.

"""

from . import defaults as D
from .model import QuadModel
from .validation import positive
from .vector import each


def _euler(x1, x2, f, beta, mean, d1, d2, h):
    return x1 + h * x2 + h * d1, x2 + h * (f + beta * mean + d2)


def _exact(x1, x2, f, beta, once, twice, d1, d2, h):
    free = f + d2  # held over the step; the input is integrated exactly
    return (x1 + h * x2 + h * d1 + beta * twice + 0.5 * h * h * free,
            x2 + beta * once + h * free)


def propagate(model, x1, x2, a_ns, b_ns, timeline, d1=0.0, d2=0.0, zoh=True):
    r"""
    Predict :math:`(X_1, X_2)` at ``b_ns`` from the state at ``a_ns``, with the inputs flown.

    In steps of at most :math:`T_0`, each with the coupling :math:`F` frozen at
    its start and the input felt over it (``timeline.mean``):
    :math:`X_2 \mathrel{+}= h(F + \beta\bar U + d_2)`, :math:`X_1 \mathrel{+}= h X_2
    + \tfrac{h^2}{2}(F + \beta\bar U + d_2) + h d_1` (the :math:`h^2` term only for
    ``zoh``: the exact hold of a constant acceleration; without it, the paper's
    Euler model). ``d1`` (rad/s) and ``d2`` (rad/s²) are disturbance rates,
    per axis or 0. With one step of :math:`T_0` and ``zoh=False`` this is the
    paper's Euler model. 3-tuples or arrays of runs x 3.
    """
    a_ns, b_ns = int(a_ns), int(b_ns)
    total = b_ns - a_ns
    if total <= 0:
        return x1, x2
    t0_ns = int(round(model.sample_period * 1e9))
    steps = 1 if total <= t0_ns else -(-total // t0_ns)
    beta = model.beta if type(x1) is tuple else model.beta_array
    t = a_ns
    for i in range(steps):
        nxt = b_ns if i == steps - 1 else a_ns + total * (i + 1) // steps
        h = (nxt - t) * 1e-9
        if zoh:
            x1, x2 = each(_exact, x1, x2, model.coupling(x2), beta, *timeline.integrals(t, nxt),
                          d1, d2, h)
        else:
            x1, x2 = each(_euler, x1, x2, model.coupling(x2), beta, timeline.mean(t, nxt), d1,
                          d2, h)
        t = nxt
    return x1, x2


def _rates(d1, d2, per_period):
    return d1 / per_period, d2 / per_period


def _estimate(x1, x2, m1, m2, p1, p2, rho, rho2, half_span, ratio):
    eta1, eta2 = -rho * m1, -rho2 * m2            # the paper's eta_hat (Table 2)
    r2 = eta2 / rho2 + x2                         # the X2 residual over the interval
    r1 = eta1 / rho + x1 - half_span * r2         # X1's, less the acceleration's share
    return p1 + r1 * ratio, p2 + r2 * ratio       # D_hat per period T0


class DisturbanceObserver:
    r"""
    Paper DTDO for the two subsystems, on measurements at arbitrary instants.

    Call :meth:`update` with each measurement (time, :math:`X_1`, :math:`X_2`)
    and the :class:`~dtdo_attitude.core.timeline.InputTimeline` of the inputs
    flown; it returns :math:`(\hat D_1, \hat D_2)` per period :math:`T_0`. The
    first measurement after :meth:`reset` only primes the memory: its estimate
    is zero, not a spike of the size of the state (after ``reset(warm=True)``,
    the estimate held before).

    Parameters
    ----------
    model : QuadModel
    rho, rho2 : float
        The paper's gains (> 0; they cancel).
    zoh : bool
        Predict with the exact hold of a constant acceleration (the ``zoh``
        discretization) instead of the paper's Euler model.

    """

    def __init__(self, model: QuadModel, rho: float = D.RHO, rho2: float = D.RHO2, zoh=False):
        self.model = model
        self.rho = positive('rho', rho)
        self.rho2 = positive('rho2', rho2)
        self.zoh = bool(zoh)
        self.reset()

    def reset(self, warm=False):
        """
        Forget the memory: the next estimate is zero.

        ``warm`` forgets only the last measurement and keeps the estimate: the
        next measurement primes the memory and the estimate held stays (a short
        gap in the measurements, the disturbance taken to persist).
        """
        self.last = None  # (t_ns, X1, X2) of the newest measurement
        if not warm:
            self.estimate = None

    @property
    def primed(self):
        """Tell whether a previous measurement is held."""
        return self.last is not None

    def update(self, t_ns, x1, x2, timeline):
        r"""
        Take the measurement at ``t_ns``; return :math:`(\hat D_1, \hat D_2)` per :math:`T_0`.

        A measurement not newer than the last one is ignored (the estimate stays).
        """
        t_ns = int(t_ns)
        last = self.last
        if last is None:
            self.last = (t_ns, x1, x2)
            if self.estimate is None:
                zero = (0.0, 0.0, 0.0) if type(x1) is tuple else x1 * 0.0
                self.estimate = (zero, zero)
            return self.estimate
        t_p, x1p, x2p = last
        if t_ns <= t_p:
            return self.estimate
        t0 = self.model.sample_period
        p1, p2 = self.estimate
        # The prediction carries the previous estimate, so that over several periods the
        # coupling F is taken at the rates the vehicle had, not at rates a large (cancelled)
        # fault would have made; what is new is the residual. Over one period F is frozen at
        # the start and this is the paper's estimate exactly (it is linear in D).
        m1, m2 = propagate(self.model, x1p, x2p, t_p, t_ns, timeline, *each(_rates, p1, p2, t0),
                           zoh=self.zoh)
        span = t_ns - t_p
        t0_ns = int(round(t0 * 1e9))
        ratio = 1.0 if span == t0_ns else t0_ns / span  # exactly the paper's on its grid
        # The share of a constant D2 in the X1 residual (not D1): H^2/2 d2 held exactly, or
        # (H - h)/2 of the X2 residual in the Euler model's steps h (none in one step).
        steps = 1 if span <= t0_ns else -(-span // t0_ns)
        half = 0.5e-9 * (span if self.zoh else span - span / steps)
        self.last = (t_ns, x1, x2)
        self.estimate = each(_estimate, x1, x2, m1, m2, p1, p2, self.rho, self.rho2, half, ratio)
        return self.estimate
