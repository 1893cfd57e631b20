"""
Default gains of the ROS controller, chosen with the stability analysis.

``a1 = zeta = -0.7`` (closed-loop poles at +0.7, about 28 ms each at
T0 = 10 ms) with the ``zoh`` discretization: spectral radius 0.70 on the
sampled continuous plant, 0.82 with an input delay of 0.3 T0, delay margin
0.47 T0, attitude-noise gain 0.70 (versus 0.2 / 1.54 / 0.077 T0 / 2.1 for the
paper's gains). See the README's "Choosing the default gains".

This module imports no ROS package; the nodes read it.
"""

from ..controller import DtdoGains
from ..parameters import CONTROLLER_PARAMETERS

DEFAULT_A1 = (-0.7, -0.7, -0.7)
DEFAULT_ZETA = (-0.7, -0.7, -0.7)
DEFAULT_GAINS = DtdoGains(a1=DEFAULT_A1, zeta=DEFAULT_ZETA, discretization='zoh')
ROS_DEFAULTS = {'a1': DEFAULT_A1, 'zeta': DEFAULT_ZETA, 'discretization': 'zoh'}


def controller_defaults():
    """Return ``{name: value}`` of every controller parameter as the node declares it."""
    return {p.name: ROS_DEFAULTS.get(p.name, p.default) for p in CONTROLLER_PARAMETERS}
