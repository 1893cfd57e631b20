"""
The one table of every parameter: names, kinds, defaults, ranges, descriptions.

A name such as ``a1`` or ``fault.onset_time`` means the same thing in
``config/*.yaml``, on the ``dtdo`` command line and as a ROS parameter, and the
core's own objects check their fields against the same entries
(:func:`checked`): one validator, one set of ranges. The ROS nodes turn each
entry into a parameter descriptor; ``dtdo params`` lists them.
"""

import math
from dataclasses import dataclass

from . import defaults as D
from .exceptions import ParameterError, ParameterTypeError

DISCRETIZATIONS = ('euler', 'zoh')


def _show(values):
    try:
        return '[' + ', '.join(repr(float(v)) for v in values) + ']'
    except (TypeError, ValueError):
        return repr(list(values))


@dataclass(frozen=True)
class ParamSpec:
    """
    One parameter.

    Attributes
    ----------
    name : str
        Dotted name.
    kind : str
        ``float``, ``int``, ``bool``, ``str``, ``float[N]`` or ``bool[N]``.
    default : object
        Default value (tuples for vectors).
    description : str
        With units.
    low, high : float or None
        Inclusive bounds for numbers (documentation and ROS ranges).
    choices : tuple of str
        Allowed strings.
    open_range : bool
        Bounds are exclusive: values in (low, high).

    """

    name: str
    kind: str
    default: object
    description: str
    low: float = None
    high: float = None
    choices: tuple = ()
    open_range: bool = False

    @property
    def size(self):
        """Vector length, or 0 for a scalar."""
        return int(self.kind.split('[')[1][:-1]) if '[' in self.kind else 0

    @property
    def span(self):
        """Return the range as text, ``(low, high)`` or ``[low, high]``, or ''."""
        if self.low is None or self.high is None:
            return ''
        if self.open_range:
            return f'({self.low:g}, {self.high:g})'
        return f'[{self.low:g}, {self.high:g}]'

    def coerce(self, value):
        """
        Return ``value`` converted to this kind and checked against the range, or raise.

        An int where a float is declared is that number; one value where N are
        declared sets all N. ParameterTypeError names a value of the wrong kind,
        ParameterError one out of range, e.g. ``zeta: expected 3 values in (-1, 1),
        got [0.2, 1.5, 0.2]``.
        """
        base = self.kind.split('[')[0]
        if self.size:
            if isinstance(value, str):
                value = [v for v in value.strip('[]()').split(',') if v.strip()]
            try:
                items = list(value)
            except TypeError:
                items = [value]
            if len(items) == 1:
                items = items * self.size
            if len(items) != self.size:
                raise ParameterTypeError(f'{self.name}: expected {self.size} values, got '
                                         f'{len(items)}: {_show(items)}')
            out = tuple(self._scalar(base, v, checked=False) for v in items)
            if base in ('float', 'int') and not all(self._inside(v) for v in out):
                raise ParameterError(f'{self.name}: expected {self.size} values in {self.span},'
                                     f' got {_show(out)}')
            return out
        return self._scalar(base, value)

    def _choice(self, value):
        if self.choices and value not in self.choices:
            names = ', '.join(c if c else "'' (empty)" for c in self.choices)
            raise ParameterError(f'{self.name}: expected one of {names}, got {value!r}')
        return value

    def _inside(self, number):
        if self.open_range:
            return self.low < number < self.high
        return not ((self.low is not None and number < self.low) or
                    (self.high is not None and number > self.high))

    def _scalar(self, base, value, checked=True):
        if base == 'str':
            return self._choice(str(value).strip())
        try:
            if base == 'bool':
                if isinstance(value, str):
                    low = value.strip().lower()
                    if low not in ('true', 'false', '1', '0', 'yes', 'no', 'on', 'off'):
                        raise ValueError(value)
                    return low in ('true', '1', 'yes', 'on')
                if not isinstance(value, (bool, int)) or value not in (0, 1):
                    raise ValueError(value)
                return bool(value)
            if isinstance(value, bool):
                raise ValueError(value)
            number = float(value)
            if base == 'int':
                if number != int(number):
                    raise ValueError(value)
                number = int(number)
        except (TypeError, ValueError):
            raise ParameterTypeError(f'{self.name}: expected a {base}, got {value!r}') from None
        if isinstance(number, float) and not math.isfinite(number):
            raise ParameterError(f'{self.name}: expected a finite number, got {value!r}')
        if checked and not self._inside(number):
            raise ParameterError(f'{self.name}: expected a value in {self.span}, got {value!r}')
        return number


PLANTS = ('euler', 'continuous', 'rigid_body', 'rotorpy')
REFERENCE_TYPES = ('erf', 'step', 'sine', 'hold', 'wave')
FAULT_TYPES = ('none', 'additive', 'loss_of_effectiveness', 'stuck')
CONTROLLER_PARAMETERS = (
    ParamSpec('sample_period', 'float', D.SAMPLE_PERIOD, 'T0, control sampling period (s)',
              1e-4, 1.0),
    ParamSpec('model.arm_length', 'float', D.ARM_LENGTH, 'l, arm length (m)', 1e-4, 10.0),
    ParamSpec('model.ixx', 'float', D.IXX, 'Ixx, roll inertia (kg m^2)', 1e-6, 100.0),
    ParamSpec('model.iyy', 'float', D.IYY, 'Iyy, pitch inertia (kg m^2)', 1e-6, 100.0),
    ParamSpec('model.izz', 'float', D.IZZ, 'Izz, yaw inertia (kg m^2)', 1e-6, 100.0),
    ParamSpec('model.drag_coefficient', 'float', D.DRAG_COEFFICIENT, 'Kd, drag coefficient (N m)',
              1e-6, 100.0),
    ParamSpec('model.motor_time_constant', 'float', D.MOTOR_TIME_CONSTANT,
              'first-order actuator lag the law and observer model (s); 0 = instant', 0.0, 1.0),
    ParamSpec('model.input_delay', 'float', 0.0,
              'tick to the instant its command acts (s): transport, mixer, ESCs; the law flies '
              'the state predicted for then. 0 = none (the paper)', 0.0, 0.1),
    ParamSpec('a1', 'float[3]', D.A1,
              'A1 diagonal; e1 pole at -a1 per axis (roll, pitch, yaw)', -1.0, 1.0,
              open_range=True),
    ParamSpec('zeta', 'float[3]', D.ZETA,
              'zeta diagonal; e2 pole at -zeta per axis', -1.0, 1.0, open_range=True),
    ParamSpec('rho', 'float', D.RHO, 'DTDO gain rho (> 0; cancels in the estimate)', 1e-9, 1e9),
    ParamSpec('rho2', 'float', D.RHO2, 'DTDO gain rho2 (> 0; cancels in the estimate)', 1e-9, 1e9),
    ParamSpec('use_observer', 'bool', True, 'feed the DTDO estimates to the law'),
    ParamSpec('discretization', 'str', D.DISCRETIZATION,
              'euler (paper) or zoh (exact for sampled plant)', choices=DISCRETIZATIONS),
    ParamSpec('lag_compensation', 'float', D.LAG_COMPENSATION,
              'fraction of model.motor_time_constant the law inverts (1 = exact)', 1e-3, 1.0),
    ParamSpec('command_limit', 'float[3]', (0.0, 0.0, 0.0),
              'per-axis |U| limit (control units: N roll/pitch, N m yaw); 0 = none', 0.0, 1e9),
    ParamSpec('joint_limit', 'bool', True, 'with the rotor constants, limit each command to '
              'what the four rotors deliver together and record that as flown; false leaves '
              "the mixing to the autopilot's allocator (PX4's, through px4_bridge)"),
    ParamSpec('observer.bandwidth', 'float', D.OBSERVER_BANDWIDTH,
              'low-pass Q-filter on the DTDO estimates (Hz); 0 = the paper\'s exact one-step '
              'estimate', 0.0, 1e4),
    ParamSpec('observer.order', 'int', D.OBSERVER_ORDER,
              'Q-filter type: 1 a first-order low-pass (a ramp fault is followed with a lag), '
              '2 the low-pass 2 L - L^2 (a ramp is followed without one)', 1, 2),
    ParamSpec('estimator.angle_gain', 'float', 1.0,
              'how much of a measured attitude the DTDO takes: K in x = p + K (y - p), p the '
              "model's prediction from the previous state, the commands flown and the "
              "estimate; 1 = the measurement (the paper); < 1 needs observer.bandwidth",
              1e-3, 1.0),
    ParamSpec('estimator.rate_gain', 'float', 1.0,
              'the same for the measured body rates (1 = the measurement, the paper)',
              1e-3, 1.0),
    ParamSpec('gains', 'str', 'manual', 'auto: design a1, zeta, lag_compensation, '
              'observer.bandwidth and command_limit from the physics (model.*, and the rotors '
              'where given); manual: fly the gains as set', choices=('auto', 'manual')),
    ParamSpec('design.imu_rate', 'float', 100.0, 'gains: auto designs for an Imu at least this '
              'fast (Hz): its samples up to one Imu period old at a tick, however many ticks '
              'that is (PX4 streams odometry at 100 Hz; a 250 Hz tick then flies samples up '
              'to 2.5 ticks old)', 1.0, 1e5),
    ParamSpec('airframe.mass', 'float', 1.0, 'vehicle mass (kg): hover, and with the rotors the '
              'command limit', 1e-4, 1e4),
    ParamSpec('airframe.geometry', 'str', 'x', 'rotor layout', choices=('x', '+')),
    ParamSpec('rotor.k_f', 'float', 0.0, 'thrust coefficient (N/(rad/s)^2); 0 = no rotor model '
              '(gains: auto then takes command_limit as given)', 0.0, 1.0),
    ParamSpec('rotor.k_m', 'float', 1e-7, 'drag-moment coefficient (N m/(rad/s)^2)',
              1e-14, 1.0),
    ParamSpec('rotor.w_min', 'float', 0.0, 'rotor speed floor (rad/s)', 0.0, 1e5),
    ParamSpec('rotor.w_max', 'float', 1000.0, 'rotor speed ceiling (rad/s)',
              0.0, 1e5),
)

SCENARIO_PARAMETERS = (
    ParamSpec('duration', 'float', D.DURATION, 'simulated time (s)', 0.0, 1e6),
    ParamSpec('plant', 'str', 'euler', 'euler (the paper model), continuous (RK4, ZOH input), '
              'rigid_body (quaternion, body rates, lagging rotors, mixer) or rotorpy '
              "(RotorPy 3.0.0's Multirotor: its dynamics, drag and allocation; one run)",
              choices=PLANTS),
    ParamSpec('rotorpy.vehicle', 'str', '', "plant rotorpy: RotorPy's own parameter set "
              "(crazyflie, hummingbird: drag included), or '' for the airframe's physics "
              'without drag', choices=('', 'crazyflie', 'hummingbird')),
    ParamSpec('integration_step', 'float', D.INTEGRATION_STEP,
              'largest RK4 step of the continuous plant (s)',
              1e-6, 1.0),
    ParamSpec('input_delay', 'float', 0.0, 'input delay in units of T0 (continuous plant)',
              0.0, 100.0),
    ParamSpec('plant.inertia_scale', 'float', 1.0, 'true inertia / controller model inertia',
              1e-3, 1e3),
    ParamSpec('reference.type', 'str', 'erf', 'erf | step | sine | hold',
              choices=REFERENCE_TYPES),
    ParamSpec('reference.amplitude', 'float[3]', D.REFERENCE_AMPLITUDE, 'per-axis amplitude (rad)',
              -10.0, 10.0),
    ParamSpec('reference.rate', 'float', D.REFERENCE_RATE, 'erf time scale c in a*erf(c t) (1/s)',
              1e-6, 1e3),
    ParamSpec('reference.frequency', 'float', 0.5, 'sine frequency (Hz)', 1e-6, 1e3),
    ParamSpec('reference.start', 'float', 0.0, 'step time (s)', 0.0, 1e6),
    ParamSpec('reference.frequencies', 'float[2]', (0.5, 0.35),
              'wave: roll and pitch frequencies of the (1 - cos) waves (Hz)', 1e-6, 1e3),
    ParamSpec('disturbance.enabled', 'bool', True, 'apply the sinusoidal d1/d2'),
    ParamSpec('disturbance.d1', 'bool', True, 'apply d1 (on the angle rates)'),
    ParamSpec('disturbance.d2', 'bool', True, 'apply d2 (on the angular accelerations)'),
    ParamSpec('disturbance.amplitudes', 'float[2]', D.DISTURBANCE_AMPLITUDES,
              'amplitudes of the two sines (rad/s for d1, rad/s^2 for d2)', -1e3, 1e3),
    ParamSpec('disturbance.omegas', 'float[2]', D.DISTURBANCE_OMEGAS,
              'angular frequencies of the two sines (rad/s)', 0.0, 1e5),
    ParamSpec('disturbance.step', 'float[3]', (0.0, 0.0, 0.0),
              'constant torque disturbance from fault.onset_time (control units)', -1e6, 1e6),
    ParamSpec('fault.type', 'str', 'additive', ' | '.join(FAULT_TYPES), choices=FAULT_TYPES),
    ParamSpec('fault.magnitude', 'float[3]', D.FAULT_MAGNITUDE,
              'additive: mu (control units); loss_of_effectiveness: lost fraction in [0, 1]; '
              'stuck: held input (control units)', -1e6, 1e6),
    ParamSpec('fault.axes', 'bool[3]', (True, True, True), 'axes the fault acts on'),
    ParamSpec('fault.onset_time', 'float', D.FAULT_ONSET, 'fault onset (s); negative = never',
              -1e6, 1e6),
    ParamSpec('fault.relative', 'bool', False,
              'fault.magnitude is a fraction of command_limit (additive faults)'),
    ParamSpec('fault.time_constant', 'float', D.FAULT_TIME_CONSTANT,
              'first-order time constant (s); 0 = step',
              0.0, 1e6),
    ParamSpec('noise.angle_std', 'float', 0.0, 'attitude measurement noise std (rad)', 0.0, 10.0),
    ParamSpec('noise.rate_std', 'float', 0.0, 'rate measurement noise std (rad/s)', 0.0, 100.0),
    ParamSpec('seed', 'int', 0, 'random seed of the sensor noise', 0, 2 ** 32 - 1),
    ParamSpec('airframe.ixy', 'float', 0.0, 'rigid_body: product of inertia (kg m^2)',
              -100., 100.),
    ParamSpec('airframe.ixz', 'float', 0.0, 'rigid_body: product of inertia (kg m^2)',
              -100., 100.),
    ParamSpec('airframe.iyz', 'float', 0.0, 'rigid_body: product of inertia (kg m^2)',
              -100., 100.),
    ParamSpec('rotor.directions', 'float[4]', (1.0, -1.0, 1.0, -1.0),
              'rigid_body: spin direction of each rotor (+1/-1, sign of its drag moment on +z)',
              -1.0, 1.0),
    ParamSpec('rotor.time_constant_scale', 'float', 1.0,
              'rigid_body: true motor time constant / model.motor_time_constant', 0.0, 1e6),
    ParamSpec('rotor_fault.loss', 'float[4]', (0.0, 0.0, 0.0, 0.0),
              'rigid_body: lost thrust fraction per rotor from fault.onset_time', 0.0, 1.0),
    ParamSpec('initial.attitude', 'float[3]', (0.0, 0.0, 0.0), 'initial attitude (rad)',
              -100.0, 100.0),
    ParamSpec('initial.rates', 'float[3]', (0.0, 0.0, 0.0), 'initial rates (rad/s)',
              -1e3, 1e3),
)


CONTROLLER_NODE_PARAMETERS = (
    ParamSpec('autostart', 'bool', True, 'configure and activate at start (ros2 run flies)'),
    ParamSpec('thread_priority', 'int', 0, 'SCHED_FIFO priority of the process\'s threads '
              '(1-99, as ros2_control\'s controller manager sets 50); 0 = normal scheduling. '
              'Needs root or an rtprio limit; refused, the node warns and runs normally', 0, 99),
    ParamSpec('state_timeout', 'float', 0.05, 'imu older than this -> zero torque (s)', 1e-3, 10.),
    ParamSpec('warm_restart', 'float', 0.5, 'after stale inputs (zero torque) for no longer '
              'than this the observer keeps its disturbance estimate and only re-primes; '
              'longer, or 0, it starts from zero (s)', 0.0, 10.0),
    ParamSpec('reference_timeout', 'float', 0.2, 'reference older than this -> zero torque (s)',
              1e-3, 100.0),
    ParamSpec('max_rate', 'float', 50.0, 'imu body rates beyond this are clipped to it; beyond '
              '10x it the sample is dropped as a broken sensor (rad/s)', 0.1, 1e4),
    ParamSpec('stamp_tolerance', 'float', 0.5, 'imu and reference stamps further than this from '
              "the controller's clock are dropped (s); 0 = no check", 0.0, 1e6),
    ParamSpec('imu_window', 'float', 0.0, 'the imu samples of the newest this-many seconds are '
              'averaged into one measurement per tick: less noise, a staler disturbance '
              'estimate (README, "Sample times"); 0 = the newest sample only. Older samples '
              'at least a period apart (a burst) are measurements of their own', 0.0, 1.0),
    ParamSpec('stability_check.plant', 'str', 'zoh',
              'plant sampling assumed when validating gains: zoh (hardware) or euler (paper)',
              choices=('zoh', 'euler')),
    ParamSpec('stability_check.delay', 'float', 0.2,
              'input delay assumed when validating gains (units of T0)', 0.0, 10.0),
    ParamSpec('stability_check.inertia_ratio', 'float[2]', (0.67, 1.5),
              'uncertainty range of (true inertia / model inertia): a live change must be stable '
              'on every plant in it, and a model change must keep the vehicle in use inside it',
              0.01, 100.0),
    ParamSpec('recovery.enabled', 'bool', True, 'fly a tumbling vehicle back with a quaternion '
              'attitude + body-rate loop (no Euler angles) before the DTDO takes over'),
    ParamSpec('recovery.enter_angle', 'float', 1.0, 'recovery engages above this attitude '
              'error from the reference (rad)', 1e-3, 3.2),
    ParamSpec('recovery.enter_rate', 'float', 10.0, 'recovery engages above this body-rate '
              'norm (rad/s)', 1e-3, 1e4),
    ParamSpec('recovery.exit_angle', 'float', 0.2, 'recovery hands back to the DTDO below this '
              'error (rad) ...', 1e-3, 3.2),
    ParamSpec('recovery.exit_rate', 'float', 1.0, '... and below this body-rate norm (rad/s)',
              1e-3, 1e4),
    ParamSpec('recovery.max_rate', 'float', 5.0, 'largest body-rate set point of the recovery '
              'attitude loop (rad/s)', 1e-3, 1e3),
    ParamSpec('recovery.rate_gain', 'float', 0.0, 'recovery body-rate gain (1/s); 0 = '
              '0.8 / model.motor_time_constant, at most 0.25 / sample_period', 0.0, 1e4),
    ParamSpec('recovery.integrator_fraction', 'float', 0.3, 'recovery rate-integrator limit, '
              'a fraction of command_limit per axis (PX4 style)', 0.0, 1.0),
    ParamSpec('sysid.amplitude', 'float', 0.0, 'identification: a PRBS test signal of this '
              'fraction of each axis\' command limit is added to the torque, axis by axis, then '
              'ends by itself (dtdo identify reads the bag); 0 = off. Setting it again starts '
              'a new run', 0.0, 0.5),
    ParamSpec('sysid.duration', 'float', 10.0, 'identification: seconds of excitation per axis',
              0.5, 600.0),
    ParamSpec('sysid.axes', 'bool[3]', (True, True, True), 'identification: roll, pitch, yaw '
              'excited (one after the other)'),
    ParamSpec('sysid.bit_time', 'float', 0.0, 'identification: seconds per half of each PRBS '
              'doublet (band about 0.1 to 0.9 / bit_time); 0 = the model\'s motor time constant '
              'within [sample_period, 0.04 s]: a band down to the motor\'s corner', 0.0, 1.0),
    ParamSpec('sysid.start_delay', 'float', 2.0, 'identification: seconds of flight before the '
              'first bit', 0.0, 600.0),
    ParamSpec('sysid.abort_error', 'float', 0.2, 'identification: the excitation ends early '
              'when a tracking error passes this (rad)', 1e-3, 3.2),
    ParamSpec('tune.file', 'str', '', 'an airframe file (dtdo tune writes one) that the '
              'dtdo_controller/apply_tuned service flies on trial; empty = none'),
    ParamSpec('tune.test_window', 'float', 5.0, 'apply_tuned: seconds the new gains must hold '
              'for before they are kept', 0.1, 600.0),
    ParamSpec('tune.revert_error', 'float', 0.1, 'apply_tuned: a tracking error past this '
              '(rad, any axis) or recovery engaging during the window flies the previous '
              'gains back', 1e-6, 3.2),
)


TABLE = {p.name: p for p in CONTROLLER_PARAMETERS + SCENARIO_PARAMETERS +
         CONTROLLER_NODE_PARAMETERS}


def checked(name, value):
    """Return ``value`` as the table's entry ``name`` takes it (kind, size, range), or raise."""
    return TABLE[name].coerce(value)
