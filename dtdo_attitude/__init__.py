"""
DTDO + discrete backstepping attitude control of a quadrotor (ROS 2 Jazzy package).

The main names are importable from here (loaded on first use, so that
``import dtdo_attitude`` stays cheap and pulls in no ROS package)::

    from dtdo_attitude import QuadModel, DtdoController, DtdoGains, load_scenario, simulate
"""

import importlib

_PUBLIC = {
    'QuadModel': 'core.model', 'DisturbanceObserver': 'core.observer',
    'DtdoController': 'core.controller', 'DtdoGains': 'core.controller',
    'AttitudeState': 'core.types', 'ReferencePreview': 'core.types',
    'DtdoError': 'core.exceptions', 'ParameterError': 'core.exceptions',
    'StateError': 'core.exceptions', 'ScenarioError': 'core.exceptions',
    'Scenario': 'params.scenario', 'simulate': 'sim.simulate',
    'SimulationResult': 'sim.simulate', 'simulate_batch': 'sim.batch',
    'Conditions': 'sim.batch', 'analyze': 'analysis.stability',
    'delay_margin': 'analysis.stability',
}
__all__ = sorted([*_PUBLIC, 'load_scenario'])


def load_scenario(name_or_path='paper', overrides=None):
    """Return a shipped scenario (or a YAML path) with ``overrides``; see ``dtdo params``."""
    from .params.scenario import load
    return load(name_or_path, overrides)


def __getattr__(name):
    if name in _PUBLIC:
        return getattr(importlib.import_module(f'.{_PUBLIC[name]}', __name__), name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
