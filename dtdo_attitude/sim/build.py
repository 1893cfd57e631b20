"""
Scenario values to simulator parts.

Turns a :class:`~dtdo_attitude.params.scenario.Scenario` into the plant,
fault, disturbance, noise and reference that the simulator runs.
"""

import numpy as np

from ..analysis.stability import analyze
from ..core.exceptions import ScenarioError
from .disturbances import NoDisturbance, SinusoidalDisturbance, StepTorqueDisturbance
from .faults import AdditiveFault, LossOfEffectiveness, NoFault, StuckActuator
from .noise import SensorNoise
from .plants import ContinuousPlant, EulerPlant
from .references import make_reference
from .rigid_body import RigidBodyPlant, RotorFault


def reference(spec):
    """Return the reference trajectory of a :class:`ReferenceSpec`."""
    return make_reference(spec.type, spec.amplitude, spec.rate, spec.frequency, spec.start,
                          spec.frequencies)


def fault(spec, period=None):
    """Return the fault of a :class:`FaultSpec`; ``period`` selects the paper's recursion."""
    if not spec.active:
        return NoFault()
    mask = np.asarray(spec.axes, dtype=float)
    mag = np.asarray(spec.magnitude, dtype=float) * mask
    if spec.type == 'additive':
        return AdditiveFault(mag, spec.onset_time, spec.time_constant, period)
    if spec.type == 'loss_of_effectiveness':
        return LossOfEffectiveness(mag, spec.onset_time)
    return StuckActuator(spec.magnitude, spec.axes, spec.onset_time)


def disturbance(spec, beta, onset=0.0):
    """Return the disturbance of a :class:`DisturbanceSpec` (``beta``: the true plant's)."""
    if any(spec.step):
        return StepTorqueDisturbance(spec.step, beta, max(onset, 0.0))
    if spec.enabled:
        return SinusoidalDisturbance(spec.amplitudes, spec.omegas, spec.d1, spec.d2)
    return NoDisturbance()


def plant(scenario):
    """Build the one-run plant the scenario names, at its initial state."""
    model, scale = scenario.model, scenario.inertia_scale
    if scenario.plant == 'rigid_body':
        loss = scenario.rotor_loss
        rotor = RotorFault(loss, onset=scenario.fault.onset_time) \
            if any(loss) and scenario.fault.onset_time >= 0.0 else None
        out = RigidBodyPlant(model, scenario.airframe, None, fault(scenario.fault), rotor,
                             scenario.integration_step)
        out.disturbance = disturbance(scenario.disturbance, out.beta, scenario.fault.onset_time)
        out.reset(scenario.initial)
        return out
    if scenario.plant == 'rotorpy':
        from .rotorpy_plant import RotorPyPlant
        if scenario.disturbance.enabled and scenario.disturbance.d1:
            raise ScenarioError('disturbance.d1: plant rotorpy takes d2 (an angular '
                                'acceleration) only; set disturbance.d1 false')
        out = RotorPyPlant(model, scenario.airframe, scenario.rotorpy_vehicle, None,
                           fault(scenario.fault), scenario.integration_step,
                           scenario.motor_time_constant_scale)
        out.disturbance = disturbance(scenario.disturbance, out.beta, scenario.fault.onset_time)
        out.reset(scenario.initial)
        return out
    if scenario.plant == 'euler':
        out = EulerPlant(model, None, fault(scenario.fault, model.sample_period),
                         inertia_scale=scale)
    else:
        out = ContinuousPlant(model, None, fault(scenario.fault), scenario.integration_step,
                              inertia_scale=scale)
    out.disturbance = disturbance(scenario.disturbance, out.beta, scenario.fault.onset_time)
    out.reset(scenario.initial)
    return out


def noise(scenario, run_id=0):
    """Return the counter-based sensor noise of the scenario (one run)."""
    return SensorNoise(scenario.noise_angle_std, scenario.noise_rate_std, scenario.seed,
                       [run_id])


def spectral_radius(scenario):
    """Linear spectral radius of the scenario's loop (plant sampling, delay, mismatch)."""
    sampling = 'euler' if scenario.plant == 'euler' else 'zoh'
    return analyze(scenario.model, scenario.gains, sampling, scenario.input_delay,
                   scenario.inertia_scale).spectral_radius
