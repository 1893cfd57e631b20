r"""
Plants that stand in for the vehicle: the paper's Euler model and a continuous one.

Both follow :class:`Plant`: :meth:`~Plant.advance` holds a command for a
duration (zero-order hold) and returns the new true state; after each call
``last_disturbance`` holds the true lumped disturbance at the start of that
interval in control units, :math:`(U_{eff} - U) + d_2/\beta`, which is what
the observer's :math:`\hat D_2/(T_0\beta)` estimates.

References
----------
Paper, the continuous model and the Euler discrete model (with
:math:`D_1 = T_0 d_1`, :math:`D_2 = T_0\beta\mu + T_0 d_2`).

"""

import math
from typing import Protocol

import numpy as np

from .disturbances import Disturbance, Fault, NoDisturbance, NoFault
from .exceptions import ParameterError
from .model import QuadModel
from .types import ZERO3, AttitudeState
from .validation import finite_vector, positive


class Plant(Protocol):
    """A simulated vehicle (attitude only)."""

    model: QuadModel
    time: float
    state: AttitudeState
    last_disturbance: tuple

    def reset(self, state: AttitudeState = None, time: float = 0.0) -> None:
        """Set the state and the clock."""

    def advance(self, u: tuple, duration: float) -> AttitudeState:
        """Hold command ``u`` (control units) for ``duration`` seconds."""


class _PlantBase:
    def __init__(self, model: QuadModel, disturbance: Disturbance = None, fault: Fault = None):
        self.model = model
        self.disturbance = NoDisturbance() if disturbance is None else disturbance
        self.fault = NoFault() if fault is None else fault
        self.reset()

    def reset(self, state: AttitudeState = None, time: float = 0.0):
        """Set the state (default at rest, level) and the clock (s)."""
        state = AttitudeState() if state is None else state
        self.state = AttitudeState.checked(state.attitude, state.rates)
        self.time = float(time)
        self.last_disturbance = ZERO3

    def _lumped(self, u, u_eff0, d2_0):
        beta = self.model.beta
        return tuple(float(u_eff0[j] - u[j] + d2_0[j] / beta[j]) for j in range(3))


class EulerPlant(_PlantBase):
    r"""
    The paper's discrete model, exactly: one :meth:`advance` per period T0.

    .. math::

        X_1(k+1) = T_0 X_2 + X_1 + D_1, \quad
        X_2(k+1) = T_0 F + X_2 + T_0\beta U + D_2,

        D_1 = T_0 d_1(t_k), \quad D_2 = T_0\beta(U_{eff} - U) + T_0 d_2(t_k)

    The step counter, not a float sum, gives :math:`t_k = k T_0`.
    """

    def reset(self, state=None, time=0.0):
        """Set the state and the clock; the clock must be a multiple of T0."""
        super().reset(state, time)
        self._k = int(round(self.time / self.model.sample_period))
        self.last_d1 = ZERO3
        self.last_d2 = ZERO3

    def advance(self, u, duration=None):
        """Step the Euler model once; ``duration`` must be T0 (or None)."""
        t0 = self.model.sample_period
        if duration is not None and abs(duration - t0) > 1e-9 * t0:
            raise ParameterError(f'duration: the Euler plant steps exactly T0 = {t0:g} s, '
                                 f'got {duration!r} (input delay needs the continuous plant)')
        t = np.array([self._k * t0])
        u = tuple(float(v) for v in u)
        u_eff = self.fault.effective(u, t)[0]
        d1 = self.disturbance.d1(t)[0]
        d2 = self.disturbance.d2(t)[0]
        beta = self.model.beta
        big_d1 = tuple(float(t0 * d1[j]) for j in range(3))
        big_d2 = tuple(float(t0 * beta[j] * (u_eff[j] - u[j]) + t0 * d2[j]) for j in range(3))
        x1, x2 = self.model.euler_step(self.state.attitude, self.state.rates, u, big_d1, big_d2)
        self.last_d1, self.last_d2 = big_d1, big_d2
        self.last_disturbance = self._lumped(u, u_eff, d2)
        self._k += 1
        self.time = self._k * t0
        self.state = AttitudeState(x1, x2)
        return self.state


class ContinuousPlant(_PlantBase):
    """
    The continuous model integrated with RK4 under a held input.

    Parameters
    ----------
    model : QuadModel
        The plant's true constants (may differ from the controller's).
    disturbance, fault
        Swappable parts; evaluated at the RK4 stage times.
    max_step : float
        Largest internal integration step (s); default 1 ms.

    """

    def __init__(self, model, disturbance=None, fault=None, max_step=1e-3):
        self.max_step = positive('integration_step', max_step)
        super().__init__(model, disturbance, fault)

    def advance(self, u, duration=None):
        """Integrate over ``duration`` (default T0) holding ``u``."""
        duration = self.model.sample_period if duration is None else float(duration)
        u = finite_vector('command', u)
        if duration == 0.0:
            return self.state
        if not duration > 0.0:
            raise ParameterError(f'duration: expected a positive time, got {duration!r}')
        n = max(1, math.ceil(duration / self.max_step - 1e-9))
        h = duration / n
        times = self.time + 0.5 * h * np.arange(2 * n + 1)
        u_eff = self.fault.effective(u, times)
        d1 = self.disturbance.d1(times)
        d2 = self.disturbance.d2(times)
        a1, a2, a3 = self.model.alpha
        # Forcing per stage time (beta*U_eff + d2, and d1) as plain floats: the
        # inner loop is scalar Python, several times faster than numpy on 6-vectors.
        g = (np.asarray(u_eff) * np.asarray(self.model.beta) + d2).tolist()
        w = d1.tolist()
        x1, x3, x5 = self.state.attitude
        x2, x4, x6 = self.state.rates
        hh, h6 = 0.5 * h, h / 6.0
        for i in range(0, 2 * n, 2):
            (w0, w1, w2), (g0, g1, g2) = w[i], g[i]
            # k1 at t
            k1a, k1b, k1c = x2 + w0, x4 + w1, x6 + w2
            k1d, k1e, k1f = a1 * x4 * x6 + g0, a2 * x2 * x6 + g1, a3 * x2 * x4 + g2
            (w0, w1, w2), (g0, g1, g2) = w[i + 1], g[i + 1]
            # k2, k3 at t + h/2
            p, q, r = x2 + hh * k1d, x4 + hh * k1e, x6 + hh * k1f
            k2a, k2b, k2c = p + w0, q + w1, r + w2
            k2d, k2e, k2f = a1 * q * r + g0, a2 * p * r + g1, a3 * p * q + g2
            p, q, r = x2 + hh * k2d, x4 + hh * k2e, x6 + hh * k2f
            k3a, k3b, k3c = p + w0, q + w1, r + w2
            k3d, k3e, k3f = a1 * q * r + g0, a2 * p * r + g1, a3 * p * q + g2
            (w0, w1, w2), (g0, g1, g2) = w[i + 2], g[i + 2]
            # k4 at t + h
            p, q, r = x2 + h * k3d, x4 + h * k3e, x6 + h * k3f
            k4a, k4b, k4c = p + w0, q + w1, r + w2
            k4d, k4e, k4f = a1 * q * r + g0, a2 * p * r + g1, a3 * p * q + g2
            x1 += h6 * (k1a + 2.0 * (k2a + k3a) + k4a)
            x3 += h6 * (k1b + 2.0 * (k2b + k3b) + k4b)
            x5 += h6 * (k1c + 2.0 * (k2c + k3c) + k4c)
            x2 += h6 * (k1d + 2.0 * (k2d + k3d) + k4d)
            x4 += h6 * (k1e + 2.0 * (k2e + k3e) + k4e)
            x6 += h6 * (k1f + 2.0 * (k2f + k3f) + k4f)
        self.last_disturbance = self._lumped(u, u_eff[0], d2[0])
        self.time += duration
        self.state = AttitudeState((x1, x3, x5), (x2, x4, x6))
        return self.state
