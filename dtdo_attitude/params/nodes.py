"""
Parameter tables of the ROS nodes, kept here without any ROS import.

The CLI, the config generator and the bag analysis read the same table as the nodes.

The controller node declares every core parameter of
:data:`~dtdo_attitude.params.table.CONTROLLER_PARAMETERS`, with the defaults
of :data:`CONTROLLER_NODE_DEFAULTS` where the node differs from the paper,
plus its own :data:`CONTROLLER_NODE_PARAMETERS`.
"""

from ..core import defaults as D
from .table import (ALL_PARAMETERS, CONTROLLER_NODE_PARAMETERS,  # noqa: F401
                    CONTROLLER_PARAMETERS, ParamSpec)

# Where the controller node's defaults differ from the paper's (see core.defaults).
CONTROLLER_NODE_DEFAULTS = {'a1': D.NODE_A1, 'zeta': D.NODE_ZETA,
                            'discretization': D.NODE_DISCRETIZATION, 'gains': 'auto',
                            'model.input_delay': D.NODE_INPUT_DELAY}

# The controller's parameter files beside PX4 SITL's SIH quadrotor, in their order (relative
# to the package's root): the airframe's physics, the bridge's overrides, SIH as flown through
# PX4 (``dtdo bench px4`` flies them; its record calls them shipped).
PX4_SIH_FILES = ('config/airframes/px4_sih.yaml', 'config/px4/offboard.yaml',
                 'config/px4/sih.yaml')

_PLANT_SHARED = ('plant', 'sample_period', 'model.arm_length', 'model.ixx', 'model.iyy',
                 'model.izz', 'model.drag_coefficient', 'model.motor_time_constant',
                 'airframe.mass', 'airframe.geometry', 'airframe.ixy', 'airframe.ixz',
                 'airframe.iyz', 'rotor.k_f', 'rotor.k_m', 'rotor.w_min', 'rotor.w_max',
                 'rotor.directions', 'rotor.time_constant_scale', 'rotor_fault.loss',
                 'rotorpy.vehicle',
                 'command_limit', 'fault.relative', 'integration_step', 'disturbance.enabled',
                 'disturbance.d1', 'disturbance.d2', 'disturbance.amplitudes',
                 'disturbance.omegas', 'disturbance.step', 'fault.type', 'fault.magnitude',
                 'fault.axes', 'fault.onset_time', 'fault.time_constant', 'noise.angle_std',
                 'noise.rate_std', 'seed', 'initial.attitude', 'initial.rates')
PLANT_PARAMETERS = tuple(ALL_PARAMETERS[n] for n in _PLANT_SHARED) + (
    ParamSpec('mode', 'str', 'realtime', 'realtime (the plant parameter: continuous or '
              'rigid_body, at physics_rate) or paper (Euler model stepped once per command)',
              choices=('realtime', 'paper')),
    ParamSpec('physics_rate', 'float', 1000.0, 'wake rate of the physics (Hz) when the imu is not '
              'ideal (deliveries are then at most a period late), and the step of lockstep; '
              'the plant is integrated exactly from event to event, each command from the '
              'instant it arrived', 1.0, 10000.0),
    ParamSpec('imu_rate', 'float', 1000.0, 'imu sample rate (Hz); with an ideal imu (no latency, '
              'jitter, drops or bursts) the node wakes at this rate, else at physics_rate',
              1.0, 10000.0),
    ParamSpec('imu_latency', 'float', 0.0, 'from an imu sample\'s measurement (its stamp) to its '
              'delivery (s)', 0.0, 1.0),
    ParamSpec('imu_jitter', 'float', 0.0, 'each imu sample falls uniformly in [slot, slot + '
              'jitter) (s; up to one period keeps the order), seeded by seed', 0.0, 1.0),
    ParamSpec('imu_drop', 'float', 0.0, 'probability that an imu sample is lost', 0.0, 0.99),
    ParamSpec('imu_burst', 'int', 1, 'imu samples held and delivered together', 1, 100),
    ParamSpec('truth_rate', 'float', 100.0, 'true attitude/disturbance publish rate (Hz), '
              'a whole number of imu periods', 1.0, 10000.0),
    ParamSpec('command_timeout', 'float', 0.05, 'without a torque_command for this long the '
              'input is zero (s): the dead-man against a controller that died', 1e-3, 10.0),
    ParamSpec('frame_id', 'str', '', 'frame of the imu and truth topics; empty = '
              '<namespace>/base_link (REP-103 FLU body frame)'),
    ParamSpec('world_frame_id', 'str', 'world', 'parent frame of the true attitude broadcast '
              'on /tf (world ENU -> frame_id; attitude only, no translation)'),
    ParamSpec('publish_clock', 'bool', False, 'be the time source: publish /clock and step in '
              'lockstep with the controller (run it and the reference with use_sim_time)'),
    ParamSpec('lockstep_timeout', 'float', 0.5, 'publish_clock: wait this long (steady s) for '
              "a period's command before going on without it", 1e-3, 60.0),
)
# The plant node starts without a scheduled fault: faults come from its inject_fault service.
PLANT_NODE_DEFAULTS = {'fault.onset_time': -1.0, 'plant': 'continuous'}

REFERENCE_PARAMETERS = tuple(ALL_PARAMETERS[f'reference.{n}'] for n in
                             ('type', 'amplitude', 'rate', 'frequency', 'start',
                              'frequencies')) + (
    ParamSpec('publish_rate', 'float', 100.0, 'publish rate (Hz)', 0.1, 10000.0),)

CONTRACT_TOPICS = ('imu', 'attitude_reference', 'torque_command',
                   'dtdo_controller/disturbance_estimate', 'dtdo_controller/tracking_error',
                   'dtdo_controller/loop_inputs', 'dtdo_controller/sysid_excitation',
                   'quad_plant_sim/true_disturbance', 'quad_plant_sim/applied_torque',
                   'quad_plant_sim/attitude', '/diagnostics', '/parameter_events', '/tf')
RECORDER_PARAMETERS = (
    ParamSpec('topics', 'str', ','.join(CONTRACT_TOPICS),
              'comma-separated topics to record (relative names resolve in the namespace); a '
              'name outside the contract takes its type and QoS from the graph; all = every '
              'topic discovered'),
    ParamSpec('output', 'str', '', 'bag directory to create (default bags/dtdo_<date>_<time>)'),
    ParamSpec('chunk_size', 'int', 262144, 'bytes of messages per MCAP chunk', 1024, 1 << 30),
    ParamSpec('flush_period', 'float', 1.0, 'close the open chunk at least this often (s)',
              0.05, 3600.0),
    ParamSpec('compression', 'str', 'zstd', 'chunk compression', choices=('zstd', 'lz4', 'none')),
    ParamSpec('scenario', 'str', '', 'scenario name stored in the bag (rosbag2 custom_data)'),
)

DEMO_PARAMETERS = (
    ParamSpec('duration', 'float', D.DURATION, 'run length (s)', 0.5, 86400.0),
    ParamSpec('fault_time', 'float', D.FAULT_ONSET, 'additive fault onset (s); negative = none',
              -1.0, 86400.0),
    ParamSpec('output_dir', 'str', 'runs', 'folder that receives the run folder'),
    ParamSpec('record', 'bool', True, 'record the topics and analyse the bag'),
    ParamSpec('figures', 'bool', True, 'write PNG figures into the run folder'),
    ParamSpec('lockstep', 'bool', False, 'run on simulated time: the plant publishes /clock and '
              'waits for each command (faster than real time, independent of the load)'),
)

_SIH = {'allocation.px': (1.0, -1.0, 1.0, -1.0), 'allocation.py': (1.0, -1.0, -1.0, 1.0),
        'allocation.km': (0.05, 0.05, -0.05, -0.05), 'vehicle.px': (0.2, -0.2, 0.2, -0.2),
        'vehicle.py': (0.2, -0.2, -0.2, 0.2)}
BRIDGE_PARAMETERS = (
    ParamSpec('px4_prefix', 'str', '/fmu', "PX4's topic prefix (a second vehicle: /px4_1/fmu)"),
    ParamSpec('command_timeout', 'float', 0.1, 'a torque_command older than this (s) is never '
              'forwarded, and the offboard heartbeat stops: PX4\'s own failsafe takes over',
              1e-3, 10.0),
    ParamSpec('offboard_rate', 'float', 20.0, 'OffboardControlMode and thrust setpoint rate '
              '(Hz; PX4 needs >= 2)', 2.0, 1000.0),
    ParamSpec('hover_thrust', 'float', 0.5, 'normalized collective thrust without a '
              'thrust_command (SIH quadx hovers at 0.5)', 0.0, 1.0),
    ParamSpec('altitude_hold', 'bool', False, 'fly the collective by a PD on PX4\'s odometry '
              'to altitude_hold.target above the start (bench tests without a position '
              'controller)'),
    ParamSpec('altitude_hold.target', 'float', 2.0, 'altitude above the start (m)', -100.0,
              1000.0),
    ParamSpec('altitude_hold.kp', 'float', 0.1, 'normalized thrust per m', 0.0, 10.0),
    ParamSpec('altitude_hold.kd', 'float', 0.15, 'normalized thrust per m/s', 0.0, 10.0),
    ParamSpec('allocation.px', 'float[4]', _SIH['allocation.px'], "PX4's CA_ROTORi_PX",
              -100.0, 100.0),
    ParamSpec('allocation.py', 'float[4]', _SIH['allocation.py'], "PX4's CA_ROTORi_PY",
              -100.0, 100.0),
    ParamSpec('allocation.km', 'float[4]', _SIH['allocation.km'], "PX4's CA_ROTORi_KM",
              -10.0, 10.0),
    ParamSpec('allocation.ct', 'float[4]', (6.5,) * 4, "PX4's CA_ROTORi_CT", 1e-6, 1e4),
    ParamSpec('vehicle.px', 'float[4]', _SIH['vehicle.px'], 'true rotor x (m, FRD, PX4\'s '
              'rotor order; SIH: SIH_L_PITCH)', -100.0, 100.0),
    ParamSpec('vehicle.py', 'float[4]', _SIH['vehicle.py'], 'true rotor y (m, FRD; SIH: '
              'SIH_L_ROLL)', -100.0, 100.0),
    ParamSpec('vehicle.thrust_max', 'float', 5.0, 'thrust of one rotor at full actuator (N; '
              'SIH_T_MAX)', 1e-6, 1e5),
    ParamSpec('vehicle.moment_max', 'float', 0.1, 'drag moment of one rotor at full actuator '
              '(N m; SIH_Q_MAX)', 1e-9, 1e4),
    ParamSpec('fault.moment', 'float[3]', (0.0, 0.0, 0.0), 'a moment fault (N m, FLU) the bridge '
              'adds to every forwarded torque from fault.onset_time on (benchmarks on PX4)',
              -1e4, 1e4),
    ParamSpec('fault.onset_time', 'float', -1.0, 'seconds after the heartbeat first went on; '
              'negative: never', -1.0, 1e6),
    ParamSpec('ack_timeout', 'float', 1.0, 'how long a service waits for PX4\'s '
              'vehicle_command_ack (s)', 0.01, 30.0),
)

# node executable -> (node name, table, defaults that differ from the table's)
NODES = {
    'controller': ('dtdo_controller', CONTROLLER_PARAMETERS + CONTROLLER_NODE_PARAMETERS,
                   CONTROLLER_NODE_DEFAULTS),
    'quad_plant_sim': ('quad_plant_sim', PLANT_PARAMETERS, PLANT_NODE_DEFAULTS),
    'reference': ('attitude_reference', REFERENCE_PARAMETERS, {}),
    'recorder': ('mcap_recorder', RECORDER_PARAMETERS, {}),
    'demo': ('dtdo_demo', DEMO_PARAMETERS, {}),
    'px4_bridge': ('px4_bridge', BRIDGE_PARAMETERS, {}),
}
CONFIG_FILES = ('controller', 'quad_plant_sim', 'reference', 'recorder')


def node_defaults(names=CONFIG_FILES):
    """Return ``{executable: {parameter: default}}`` as each node declares it."""
    out = {}
    for exe in names:
        _, specs, overrides = NODES[exe]
        out[exe] = {s.name: overrides.get(s.name, s.default) for s in specs}
    return out


def controller_defaults():
    """Return ``{name: value}`` of every core parameter as the controller node declares it."""
    return {p.name: CONTROLLER_NODE_DEFAULTS.get(p.name, p.default)
            for p in CONTROLLER_PARAMETERS}


def vehicle_namespaces(text):
    """
    Return the vehicle namespaces of a ``vehicles:=uav1,uav2`` launch argument.

    Each must be a ROS name token (a letter, then letters, digits or ``_``) and
    appear once; anything else raises ParameterError naming the value.
    """
    import re

    from ..core.exceptions import ParameterError

    names = [n.strip() for n in str(text).split(',') if n.strip()]
    bad = [n for n in names if not re.fullmatch(r'[A-Za-z][A-Za-z0-9_]*', n)]
    if not names or bad or len(set(names)) != len(names):
        raise ParameterError(f'vehicles: expected distinct ROS name tokens separated by '
                             f'commas (e.g. uav1,uav2), got {text!r}')
    return names
