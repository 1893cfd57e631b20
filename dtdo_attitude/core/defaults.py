r"""
Every default value of the package, once: the paper's and the ROS node's.

The parameter table (:mod:`dtdo_attitude.params.table`), the dataclasses of
the core and the simulator, and the shipped YAML files all read these names;
a test checks the YAML files and the README against them.

References
----------
Paper, Table 1 (model constants), Table 4 (scenario: reference, disturbances,
fault, gains).

"""

import math

# Table 1: the vehicle.
ARM_LENGTH = 0.2            # l (m)
IXX = 0.03                  # kg m^2
IYY = 0.03
IZZ = 0.04
DRAG_COEFFICIENT = 0.4      # Kd (N m)
SAMPLE_PERIOD = 0.01        # T0 (s)
MOTOR_TIME_CONSTANT = 0.0   # s: the paper's actuators act instantly

# Table 4: the law and the observer.
A1 = (0.02, 0.02, 0.02)
ZETA = (0.2, 0.2, 0.2)
RHO = 0.1
RHO2 = 0.1
DISCRETIZATION = 'euler'
LAG_COMPENSATION = 1.0      # fraction of model.motor_time_constant the law inverts
OBSERVER_BANDWIDTH = 0.0    # Hz; 0 = the paper's exact one-step estimate (no Q-filter)
OBSERVER_ORDER = 1          # the Q-filter: 1 a low-pass, 2 one that follows a ramp

# Table 4: the scenario.
DURATION = 30.0                                  # s
REFERENCE_AMPLITUDE = (1.5, 2.0, 0.0)            # rad: phi_d, theta_d, psi_d = a erf(c t)
REFERENCE_RATE = 0.3                             # c (1/s)
DISTURBANCE_AMPLITUDES = (0.002, 0.002)          # d = a1 sin(w1 t) + a2 sin(w2 t)
DISTURBANCE_OMEGAS = (math.pi, 10.0 * math.pi)   # rad/s
FAULT_MAGNITUDE = (5.0, 5.0, 5.0)                # Delta mu (control units)
FAULT_ONSET = 10.0                               # s
FAULT_TIME_CONSTANT = 1.0                        # s: mu(k+1) = mu + T0 (-mu + dmu)

# The ROS controller node: gains chosen with the stability analysis for a loop
# with transport delay (README, "Choosing the default gains"): poles at +0.7,
# spectral radius 0.70 on the sampled continuous plant, delay margin 0.47 T0.
NODE_A1 = (-0.7, -0.7, -0.7)
NODE_ZETA = (-0.7, -0.7, -0.7)
NODE_DISCRETIZATION = 'zoh'
# From a tick to its command acting in a ROS loop on one machine (publish, DDS, the consumer's
# executor, its next physics step): 1.7-6.2 ms measured here between the nodes of one process.
# The node's model takes the middle; its gains are designed for a true delay of 0 to 0.6 T0.
NODE_INPUT_DELAY = 0.003


# Simulation.
INTEGRATION_STEP = 1e-3      # s, largest RK4 step of the continuous plant
DIVERGENCE_BOUND = 1e3       # rad or rad/s: beyond it a run has diverged
