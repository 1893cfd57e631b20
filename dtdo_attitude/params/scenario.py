"""
Scenarios: typed bundles of model, gains, plant, reference, disturbance and fault.

A scenario file in ``config/scenarios/<name>.yaml`` (nested or dotted keys of
:mod:`dtdo_attitude.params.table`) plus ``--set`` overrides resolve to one
:class:`Scenario`. It holds values only; :mod:`dtdo_attitude.sim.build` turns
it into plants, faults, disturbances, noise and references.
"""

import os
import sys
from dataclasses import dataclass, replace

from ..analysis.design import Box, command_limit_of, design
from ..core.airframe import Airframe
from ..core.controller import DtdoGains
from ..core.exceptions import DtdoError, ScenarioError
from ..core.model import QuadModel
from ..core.types import AttitudeState
from .table import ALL_PARAMETERS, flatten, resolve


def config_dir():
    """
    Return the ``config`` folder: the source tree's, else the installed share one.

    Installed, the share folder is found from the package's own place
    (``<prefix>/lib/pythonX.Y/site-packages/dtdo_attitude`` -> ``<prefix>/share``, a
    colcon install), from the interpreter's prefix (a pip install) or through the ament
    index, whichever holds it: a colcon overlay whose ament index is not on
    ``AMENT_PREFIX_PATH`` still finds its own files.
    """
    pkg = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    prefix = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(pkg))))
    candidates = [os.path.join(os.path.dirname(pkg), 'config'),
                  os.path.join(prefix, 'share', 'dtdo_attitude', 'config'),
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
    """
    Fault of a scenario (built by :func:`dtdo_attitude.sim.build.fault`).

    Attributes
    ----------
    type : str
        ``none``, ``additive``, ``loss_of_effectiveness`` or ``stuck``.
    magnitude : tuple of float
        mu (control units), lost fraction, or the stuck value, per axis.
    axes : tuple of bool
        Axes the fault acts on.
    onset_time : float
        Onset (s); negative means never.
    time_constant : float
        First-order time constant of the additive fault (s); 0 is a step.

    """

    type: str
    magnitude: tuple
    axes: tuple
    onset_time: float
    time_constant: float

    @property
    def active(self):
        """Tell whether the fault ever happens."""
        return self.type != 'none' and self.onset_time >= 0.0


@dataclass(frozen=True)
class DisturbanceSpec:
    """
    External disturbance of a scenario: the paper's sines or a torque step.

    Attributes
    ----------
    enabled, d1, d2 : bool
        Sines on, and on which channel (rates d1, accelerations d2).
    amplitudes : tuple of float
        Amplitudes of the two sines (rad/s for d1, rad/s² for d2).
    omegas : tuple of float
        Their angular frequencies (rad/s).
    step : tuple of float
        A constant torque from the fault onset (control units); replaces the sines.

    """

    enabled: bool
    d1: bool
    d2: bool
    amplitudes: tuple
    omegas: tuple
    step: tuple


@dataclass(frozen=True)
class ReferenceSpec:
    """Reference of a scenario (type, amplitude rad, erf rate 1/s, sine Hz, step time s)."""

    type: str
    amplitude: tuple
    rate: float
    frequency: float
    start: float
    frequencies: tuple


@dataclass(frozen=True)
class Scenario:
    """
    Everything one closed-loop simulation needs, as values.

    Attributes
    ----------
    name : str
        Scenario name (file stem).
    model : QuadModel
        The controller's model; the plant's inertia is ``inertia_scale`` times it.
    gains : DtdoGains
        Controller gains and options.
    plant : str
        ``euler`` or ``continuous``.
    duration, integration_step : float
        Simulated time and largest RK4 step (s).
    input_delay : float
        Input delay in units of T0 (exact, sub-sample).
    inertia_scale : float
        True inertia / model inertia.
    reference, disturbance, fault : ReferenceSpec, DisturbanceSpec, FaultSpec
    noise_angle_std, noise_rate_std : float
        Measurement noise (rad, rad/s), counter-based, keyed by ``seed``.
    initial : AttitudeState
    airframe : Airframe or None
        The rigid-body vehicle (``plant: rigid_body``): the model's inertia and
        arm plus the ``airframe.*`` and ``rotor.*`` values.
    rotor_loss : tuple of 4 float
        Lost thrust fraction per rotor from the fault onset (rigid body).
    motor_time_constant_scale : float
        True motor time constant / the model's (rigid body).
    rotorpy_vehicle : str
        ``plant: rotorpy``: RotorPy's own vehicle, or '' for the airframe's physics.

    """

    name: str
    model: QuadModel
    gains: DtdoGains
    plant: str
    duration: float
    integration_step: float
    input_delay: float
    inertia_scale: float
    reference: ReferenceSpec
    disturbance: DisturbanceSpec
    fault: FaultSpec
    noise_angle_std: float
    noise_rate_std: float
    seed: int
    initial: AttitudeState
    airframe: object = None
    rotor_loss: tuple = (0.0, 0.0, 0.0, 0.0)
    motor_time_constant_scale: float = 1.0
    rotorpy_vehicle: str = ''

    @property
    def fault_time(self):
        """Onset of the fault (s), or None without a fault."""
        return self.fault.onset_time if self.fault.active else None


def model_of(values):
    """
    Return the controller's :class:`QuadModel` from flat controller parameter values.

    With rotor constants (``rotor.k_f`` > 0) and ``joint_limit`` the model carries
    the rotors: the controller limits its commands to what they deliver together.
    """
    model = QuadModel(values['model.arm_length'], values['model.ixx'], values['model.iyy'],
                      values['model.izz'], values['model.drag_coefficient'],
                      values['sample_period'], values['model.motor_time_constant'],
                      values['model.input_delay'])
    if values.get('rotor.k_f', 0.0) > 0.0 and values.get('joint_limit', True):
        model = replace(model, rotors=_rotors(values, model))
    return model


def build_core(values):
    """
    Return ``(QuadModel, DtdoGains)`` from flat controller parameter values.

    With ``gains: auto`` the gains are the design for the model's physics
    (:func:`~dtdo_attitude.analysis.design.design`), the command limit from the
    rotor constants where ``rotor.k_f`` is given (else ``command_limit`` as set).
    """
    model = model_of(values)
    d = design_of(values, model)
    if d is not None:
        return model, replace(d.gains, rho=values['rho'], rho2=values['rho2'])
    gains = DtdoGains(values['a1'], values['zeta'], values['rho'], values['rho2'],
                      values['use_observer'], values['discretization'],
                      values['command_limit'], values['lag_compensation'],
                      values['observer.bandwidth'], values['observer.order'],
                      values['estimator.angle_gain'], values['estimator.rate_gain'])
    return model, gains


def design_of(values, model=None):
    """
    Return the :class:`~dtdo_attitude.analysis.design.Design` of ``gains: auto``, or None.

    Cached: the node's configure, its live checks and a replay of its bag find the
    same design without running it again.
    """
    if values.get('gains', 'manual') != 'auto':
        return None
    if model is None:
        model = model_of(values)
    limit = tuple(values['command_limit'])
    if values.get('rotor.k_f', 0.0) > 0.0:
        limit = command_limit_of(model.rotors or _rotors(values, model), model)
    age = 1.0 / (values.get('design.imu_rate', 100.0) * model.sample_period)
    return design(model, limit, Box(age=(0.0, age)), use_observer=values['use_observer'],
                  observer_order=values.get('observer.order', 1),
                  estimator_gains=(values.get('estimator.angle_gain', 1.0),
                                   values.get('estimator.rate_gain', 1.0)))


RIGID_PLANTS = ('rigid_body', 'rotorpy')  # plants of a vehicle with rotors (an Airframe)
DESIGNED = ('a1', 'zeta', 'lag_compensation', 'observer.bandwidth', 'discretization',
            'command_limit')


def as_manual(values):
    """
    Return ``values`` with ``gains: manual`` and the designed gains written out.

    Switching a ``gains: auto`` controller (or a replay of its bag) to manual
    keeps flying the design until another gain is set: the table's defaults
    are not what the vehicle flew.
    """
    d = design_of(values)
    if d is None:
        return dict(values)
    g = d.gains
    return {**values, 'gains': 'manual', 'a1': tuple(g.a1), 'zeta': tuple(g.zeta),
            'lag_compensation': g.lag_compensation, 'observer.bandwidth': g.observer_bandwidth,
            'discretization': g.discretization, 'command_limit': tuple(g.command_limit)}


def with_changes(values, changes):
    """Return ``values`` after ``changes`` as the node applies them (to manual: design kept)."""
    if changes.get('gains') == 'manual' and values.get('gains') == 'auto':
        values = as_manual(values)
    return {**values, **changes}


def _rotors(values, model):
    """Return the vehicle the rotor constants describe (for its authority around hover)."""
    try:
        return Airframe(values['airframe.mass'], (model.ixx, model.iyy, model.izz, 0.0, 0.0, 0.0),
                        model.arm_length, values['airframe.geometry'], values['rotor.k_f'],
                        values['rotor.k_m'], values['rotor.w_min'], values['rotor.w_max'],
                        model.motor_time_constant)
    except DtdoError as exc:
        raise ScenarioError(f'the rotor constants (the command limit of gains: auto, and '
                            f'what the rotors deliver together): {exc}') from None


def from_values(values, name='custom'):
    """Build a :class:`Scenario` from flat parameter values (checked and coerced)."""
    v = resolve(values)
    model, gains = build_core(v)
    if v['plant'] == 'euler' and v['input_delay'] > 0.0:
        raise ScenarioError(f'input_delay: the euler plant has no sub-sample time, got '
                            f'{v["input_delay"]!r} (use plant=continuous)')
    magnitude = v['fault.magnitude']
    if v['fault.relative']:  # a fraction of each axis' authority: as flown, or the rotors'
        limit = gains.command_limit
        if not all(limit) and v['plant'] in RIGID_PLANTS:
            limit = command_limit_of(airframe_of(v, model), model)
        if not all(limit):
            raise ScenarioError('fault.relative: needs a command_limit on every axis (or the '
                                f'rotors of a rigid body), got {list(limit)}')
        magnitude = tuple(m * c for m, c in zip(magnitude, limit))
    fault = FaultSpec(v['fault.type'], magnitude, v['fault.axes'],
                      v['fault.onset_time'], v['fault.time_constant'])
    fractions = all(0.0 <= m <= 1.0 for m in fault.magnitude)
    if fault.type == 'loss_of_effectiveness' and not fractions:
        raise ScenarioError(f'fault.magnitude: loss_of_effectiveness expects fractions in '
                            f'[0, 1], got {list(fault.magnitude)}')
    disturbance = DisturbanceSpec(v['disturbance.enabled'], v['disturbance.d1'],
                                  v['disturbance.d2'], v['disturbance.amplitudes'],
                                  v['disturbance.omegas'], v['disturbance.step'])
    reference = ReferenceSpec(v['reference.type'], v['reference.amplitude'],
                              v['reference.rate'], v['reference.frequency'],
                              v['reference.start'], v['reference.frequencies'])
    airframe = airframe_of(v, model) if v['plant'] in RIGID_PLANTS else None
    return Scenario(name, model, gains, v['plant'], v['duration'], v['integration_step'],
                    v['input_delay'], v['plant.inertia_scale'], reference, disturbance, fault,
                    v['noise.angle_std'], v['noise.rate_std'], v['seed'],
                    AttitudeState.checked(v['initial.attitude'], v['initial.rates']),
                    airframe, v['rotor_fault.loss'], v['rotor.time_constant_scale'],
                    v['rotorpy.vehicle'])


def airframe_of(values, model):
    """Return the rigid-body :class:`Airframe` of resolved values (the true vehicle)."""
    s = values['plant.inertia_scale']
    return Airframe(values['airframe.mass'],
                    (s * model.ixx, s * model.iyy, s * model.izz, s * values['airframe.ixy'],
                     s * values['airframe.ixz'], s * values['airframe.iyz']),
                    model.arm_length, values['airframe.geometry'], values['rotor.k_f'],
                    values['rotor.k_m'], values['rotor.w_min'], values['rotor.w_max'],
                    model.motor_time_constant * values['rotor.time_constant_scale'],
                    tuple(int(round(d)) for d in values['rotor.directions']))


def scenario_names():
    """Names of the scenario files shipped with the package."""
    folder = os.path.join(config_dir(), 'scenarios')
    return sorted(f[:-5] for f in os.listdir(folder) if f.endswith('.yaml'))


def _read_config(what, folder, name_or_path, names):
    """Return ``(path, parsed YAML)`` of a file given by path or shipped name (config/folder)."""
    import yaml

    path = name_or_path
    if not os.path.isfile(path):
        path = os.path.join(config_dir(), folder, f'{name_or_path}.yaml')
    if not os.path.isfile(path):
        raise ScenarioError(f'{what}: no file or shipped {what} named {name_or_path!r} '
                            f'(shipped: {", ".join(names())})')
    try:
        with open(path, encoding='utf-8') as fh:
            return path, yaml.safe_load(fh) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ScenarioError(f'{what} {path}: cannot read: {exc}') from None


def load_values(name_or_path):
    """Read a scenario file (shipped name or path) into flat values."""
    path, tree = _read_config('scenario', 'scenarios', name_or_path, scenario_names)
    if not isinstance(tree, dict):
        raise ScenarioError(f'scenario {path}: expected a mapping of parameters')
    tree.pop('description', None)
    return flatten(tree)


def load(name_or_path, overrides=None, airframe=None):
    """
    Return the scenario from a file (or shipped name), on ``airframe``, with overrides applied.

    The airframe's values replace the scenario's; ``overrides`` (``--set``) come last.
    """
    values = load_values(name_or_path)
    if airframe is not None:
        values.update(load_airframe(airframe))
    values.update(overrides or {})
    stem = os.path.splitext(os.path.basename(name_or_path))[0]
    return from_values(values, stem)


AIRFRAME_REQUIRED = ('sample_period', 'model.arm_length', 'model.ixx', 'model.iyy', 'model.izz',
                     'model.motor_time_constant')
RIGID_BODY_REQUIRED = ('airframe.mass', 'rotor.k_f', 'rotor.k_m', 'rotor.w_min', 'rotor.w_max')


def airframe_names():
    """Names of the airframe files shipped with the package."""
    folder = os.path.join(config_dir(), 'airframes')
    return sorted(f[:-5] for f in os.listdir(folder) if f.endswith('.yaml'))


def load_airframe(name_or_path):
    """
    Read ``config/airframes/<name>.yaml`` (``/**: ros__parameters:`` form) into flat values.

    Raises ScenarioError naming the field for a missing or non-physical value
    (a negative inertia, ``w_max <= w_min``, a negative time constant, ...).
    """
    path, tree = _read_config('airframe', 'airframes', name_or_path, airframe_names)
    try:
        params = tree['/**']['ros__parameters']
    except (KeyError, TypeError) as exc:
        raise ScenarioError(f'airframe {path}: expected a "/**: ros__parameters:" mapping '
                            f'({exc})') from None
    values = flatten(params)
    unknown = sorted(set(values) - set(ALL_PARAMETERS))
    if unknown:
        raise ScenarioError(f'airframe {path}: unknown parameter {unknown[0]!r}')
    required = AIRFRAME_REQUIRED + (RIGID_BODY_REQUIRED if values.get('plant') in RIGID_PLANTS
                                    else ())
    missing = [k for k in required if k not in values]
    if missing:
        raise ScenarioError(f'airframe {path}: missing {", ".join(missing)}')
    resolved = resolve(values)
    model, _ = build_core(resolved)
    if resolved['plant'] in RIGID_PLANTS:
        try:
            airframe_of(resolved, model)
        except DtdoError as exc:
            raise ScenarioError(f'airframe {path}: {exc}') from None
    return values
