r"""
The paper's discrete-time disturbance observer (DTDO).

.. math::

    \hat\eta_1(k+1) = -\rho\,(T_0 X_2(k) + X_1(k)), \qquad
    \hat D_1(k) = \hat\eta_1(k)/\rho + X_1(k)

    \hat\eta_2(k+1) = -\rho_2\,(T_0 F(k) + X_2(k) + T_0 \beta U(k)), \qquad
    \hat D_2(k) = \hat\eta_2(k)/\rho_2 + X_2(k)

Substituting the update into the estimate gives
:math:`\hat D_1(k) = X_1(k) - X_1(k-1) - T_0 X_2(k-1)`: the observer is an
exact one-step-delayed reconstruction and :math:`\rho, \rho_2` cancel. They
are kept because the paper has them, not because they tune anything.

References
----------
Paper, "Design of the Discrete-Time Disturbance Observer", Table 2.

"""

from dataclasses import dataclass

from . import defaults as D
from .model import QuadModel
from .validation import positive

_ZERO3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ObserverStatus:
    r"""
    Estimates of the last :meth:`DisturbanceObserver.estimate` call.

    Attributes
    ----------
    d1_hat : tuple of float
        :math:`\hat D_1(k)` (rad, per sample).
    d2_hat : tuple of float
        :math:`\hat D_2(k)` (rad/s, per sample).

    """

    d1_hat: tuple = _ZERO3
    d2_hat: tuple = _ZERO3


class DisturbanceObserver:
    r"""
    Paper DTDO for the two subsystems, one call pair per sample.

    Call :meth:`estimate` with the measured state of sample k, then
    :meth:`advance` with the same state and the command actually applied
    (after saturation), which forms :math:`\hat\eta(k+1)`.

    Before the first sample the memory is empty; the first :meth:`estimate`
    initialises :math:`\hat\eta(0) = -\rho X(0)` so that
    :math:`\hat D(0) = 0` instead of a spike of the size of the state.
    """

    def __init__(self, model: QuadModel, rho: float = D.RHO, rho2: float = D.RHO2):
        self.model = model
        self.rho = positive('rho', rho)
        self.rho2 = positive('rho2', rho2)
        self.reset()

    def reset(self):
        """Forget the memory: the next estimate is zero."""
        self._eta1 = None
        self._eta2 = None
        self.status = ObserverStatus()

    @property
    def memory(self):
        r"""
        Observer memory :math:`(M_1, M_2)` with :math:`\hat D(k) = X(k) - M(k)`.

        :math:`M_1(k) = X_1(k-1) + T_0 X_2(k-1)` and
        :math:`M_2(k) = T_0 F(k-1) + X_2(k-1) + T_0 \beta U(k-1)`, that is
        :math:`-\hat\eta/\rho`; None before the first sample.
        """
        if self._eta1 is None:
            return None
        return (tuple(-v / self.rho for v in self._eta1),
                tuple(-v / self.rho2 for v in self._eta2))

    @memory.setter
    def memory(self, value):
        m1, m2 = value
        self._eta1 = tuple(-self.rho * float(v) for v in m1)
        self._eta2 = tuple(-self.rho2 * float(v) for v in m2)

    @property
    def primed(self):
        r"""Tell whether the observer holds :math:`\hat\eta(k)` from a previous sample."""
        return self._eta1 is not None

    def estimate(self, x1, x2):
        r"""Return :math:`(\hat D_1(k), \hat D_2(k))` from the stored memory."""
        rho, rho2 = self.rho, self.rho2
        if self._eta1 is None:
            self._eta1 = tuple(-rho * v for v in x1)
            self._eta2 = tuple(-rho2 * v for v in x2)
            self.status = ObserverStatus()
            return _ZERO3, _ZERO3
        d1 = tuple(self._eta1[j] / rho + x1[j] for j in range(3))
        d2 = tuple(self._eta2[j] / rho2 + x2[j] for j in range(3))
        self.status = ObserverStatus(d1, d2)
        return d1, d2

    def advance(self, x1, x2, u_applied, coupling=None):
        r"""
        Form :math:`\hat\eta_1(k+1), \hat\eta_2(k+1)` from sample k.

        ``coupling`` is :math:`F(k)` if the caller has it already.
        """
        t0 = self.model.sample_period
        beta = self.model.beta
        f = self.model.coupling(x2) if coupling is None else coupling
        rho, rho2 = self.rho, self.rho2
        self._eta1 = tuple(-rho * (t0 * x2[j] + x1[j]) for j in range(3))
        self._eta2 = tuple(-rho2 * (t0 * f[j] + x2[j] + t0 * beta[j] * u_applied[j])
                           for j in range(3))
