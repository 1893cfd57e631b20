"""
Scenarios: typed bundles of model, gains, plant, reference, disturbance and fault.

A scenario file in ``config/scenarios/<name>.yaml`` (nested or dotted keys of
:mod:`dtdo_attitude.parameters`) plus ``--set`` overrides resolve to one
:class:`Scenario`; its builders make the swappable parts.
"""

import os
import sys
from dataclasses import dataclass

import numpy as np

from .controller import DtdoController, DtdoGains
from .disturbances import (AdditiveFault, LossOfEffectiveness, NoDisturbance, NoFault,
                           SensorNoise, SinusoidalDisturbance, StepTorqueDisturbance,
                           StuckActuator)
from .exceptions import ScenarioError
from .model import QuadModel
from .parameters import flatten, resolve
from .plant import ContinuousPlant, EulerPlant
from .references import make_reference
from .types import AttitudeState


def config_dir():
    """Return the ``config`` folder: the source tree's, else the installed share one."""
    here = os.path.dirname(os.path.abspath(__file__))
    candidates = [os.path.join(os.path.dirname(here), 'config'),
                  os.path.join(sys.prefix, 'share', 'dtdo_attitude', 'config')]
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(os.path.join(get_package_share_directory('dtdo_attitude'), 'config'))
    except Exception:  # noqa: B902 - ament index absent or package not installed there
        pass
    for path in candidates:
        if os.path.isdir(os.path.join(path, 'scenarios')):
            return path
    return candidates[0]


@dataclass(frozen=True)
class FaultSpec:
    """Fault of a scenario (see :mod:`dtdo_attitude.disturbances`)."""

    type: str = 'additive'
    magnitude: tuple = (5.0, 5.0, 5.0)
    axes: tuple = (True, True, True)
    onset_time: float = 10.0
    time_constant: float = 1.0

    @property
    def active(self):
        """Tell whether the fault ever happens."""
        return self.type != 'none' and self.onset_time >= 0.0

    def build(self, period=None):
        """Return the fault object; ``period`` selects the paper's discrete recursion."""
        if not self.active:
            return NoFault()
        mask = np.asarray(self.axes, dtype=float)
        mag = tuple((np.asarray(self.magnitude) * mask).tolist())
        if self.type == 'additive':
            return AdditiveFault(mag, self.onset_time, self.time_constant, period)
        if self.type == 'loss_of_effectiveness':
            return LossOfEffectiveness(mag, self.onset_time)
        return StuckActuator(self.magnitude, self.axes, self.onset_time)


@dataclass(frozen=True)
class Scenario:
    """
    Everything one closed-loop simulation needs, typed.

    Attributes
    ----------
    name : str
        Scenario name (file stem).
    model : QuadModel
        The controller's model.
    gains : DtdoGains
        Controller gains and options.
    plant : str
        ``euler`` or ``continuous``.
    duration : float
        Simulated time (s).

    """

    name: str
    model: QuadModel
    gains: DtdoGains
    plant: str
    duration: float
    integration_step: float
    input_delay: float
    inertia_scale: float
    reference: object
    disturbance: object
    fault: FaultSpec
    noise_angle_std: float
    noise_rate_std: float
    seed: int
    initial: AttitudeState

    @property
    def fault_time(self):
        """Onset of the fault (s), or None without a fault."""
        return self.fault.onset_time if self.fault.active else None

    def plant_model(self):
        """Return the true plant constants (inertia mismatch applied)."""
        return self.model if self.inertia_scale == 1.0 else self.model.scaled(self.inertia_scale)

    def make_plant(self):
        """Build the plant the scenario names, at its initial state."""
        model = self.plant_model()
        if self.plant == 'euler':
            plant = EulerPlant(model, self.disturbance, self.fault.build(model.sample_period))
        else:
            plant = ContinuousPlant(model, self.disturbance, self.fault.build(),
                                    self.integration_step)
        plant.reset(self.initial)
        return plant

    def make_controller(self):
        """Build the DTDO controller of the scenario."""
        return DtdoController(self.model, self.gains)

    def make_noise(self):
        """Build the seeded sensor noise."""
        return SensorNoise(self.noise_angle_std, self.noise_rate_std,
                           np.random.default_rng(self.seed))


def build_core(values):
    """Return ``(QuadModel, DtdoGains)`` from flat controller parameter values."""
    model = QuadModel(values['model.arm_length'], values['model.ixx'], values['model.iyy'],
                      values['model.izz'], values['model.drag_coefficient'],
                      values['sample_period'])
    gains = DtdoGains(values['a1'], values['zeta'], values['rho'], values['rho2'],
                      values['use_observer'], values['discretization'],
                      values['command_limit'])
    return model, gains


def from_values(values, name='custom'):
    """Build a :class:`Scenario` from resolved flat parameter values."""
    v = resolve(values)
    model, gains = build_core(v)
    if v['plant'] == 'euler' and v['input_delay'] > 0.0:
        raise ScenarioError(f'input_delay: the euler plant has no sub-sample time, got '
                            f'{v["input_delay"]!r} (use plant=continuous)')
    fault = FaultSpec(v['fault.type'], v['fault.magnitude'], v['fault.axes'],
                      v['fault.onset_time'], v['fault.time_constant'])
    fractions = all(0.0 <= m <= 1.0 for m in fault.magnitude)
    if fault.type == 'loss_of_effectiveness' and not fractions:
        raise ScenarioError(f'fault.magnitude: loss_of_effectiveness expects fractions in '
                            f'[0, 1], got {list(fault.magnitude)}')
    if any(v['disturbance.step']):
        onset = max(v['fault.onset_time'], 0.0)
        disturbance = StepTorqueDisturbance(v['disturbance.step'], model.beta, onset)
    elif v['disturbance.enabled']:
        disturbance = SinusoidalDisturbance(v['disturbance.amplitudes'], v['disturbance.omegas'],
                                            v['disturbance.d1'], v['disturbance.d2'])
    else:
        disturbance = NoDisturbance()
    reference = make_reference(v['reference.type'], v['reference.amplitude'],
                               v['reference.rate'], v['reference.frequency'],
                               v['reference.start'])
    return Scenario(name, model, gains, v['plant'], v['duration'], v['integration_step'],
                    v['input_delay'], v['plant.inertia_scale'], reference, disturbance, fault,
                    v['noise.angle_std'], v['noise.rate_std'], v['seed'],
                    AttitudeState(v['initial.attitude'], v['initial.rates']))


def scenario_names():
    """Names of the scenario files shipped with the package."""
    folder = os.path.join(config_dir(), 'scenarios')
    return sorted(f[:-5] for f in os.listdir(folder) if f.endswith('.yaml'))


def load_values(name_or_path):
    """Read a scenario file (shipped name or path) into flat values."""
    import yaml

    path = name_or_path
    if not os.path.isfile(path):
        path = os.path.join(config_dir(), 'scenarios', f'{name_or_path}.yaml')
    if not os.path.isfile(path):
        raise ScenarioError(f'scenario: no file or shipped scenario named {name_or_path!r} '
                            f'(shipped: {", ".join(scenario_names())})')
    try:
        with open(path, encoding='utf-8') as fh:
            tree = yaml.safe_load(fh) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ScenarioError(f'scenario {path}: cannot read: {exc}') from None
    if not isinstance(tree, dict):
        raise ScenarioError(f'scenario {path}: expected a mapping of parameters')
    tree.pop('description', None)
    return flatten(tree)


def load(name_or_path, overrides=None):
    """Return the scenario from a file (or shipped name) with overrides applied."""
    values = load_values(name_or_path)
    values.update(overrides or {})
    stem = os.path.splitext(os.path.basename(name_or_path))[0]
    return from_values(values, stem)
