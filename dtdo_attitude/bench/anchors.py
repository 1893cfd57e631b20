r"""
The gains people fly, untuned: PX4's shipped multicopter defaults and the Crazyflie firmware's.

Each anchor converts its source's parameters, in its source's units, to the
batch controllers' (angular acceleration for :class:`~.baselines.BatchPid`,
control units per output count for :class:`~.baselines.BatchCrazyfliePid`),
through the vehicle's own physics, and flies at its source's loop rate. Both
get the benchmark's reference rates fed forward into their rate setpoints, as
every controller here does (PX4's attitude setpoint carries only a yaw rate, the
firmware's none: without it their errors on the airframe waves are those of
tracking lag, 4-5e-2 rad).

PX4 (``MC_*`` defaults, PX4-Autopilot main 02e73e3b6f, the version
``../shared/px4`` builds): the rate controller's output is a normalized torque
:math:`\tau_n`; the vehicle makes :math:`m = A\,\tau_n` of it
(:class:`~dtdo_attitude.core.px4.TorqueNormalizer`, PX4's allocation against
the true rotors), so a gain :math:`K` on :math:`\tau_n` is :math:`K A_{ii} / J_i`
in rad/s² per unit of error.

Crazyflie (``platform_defaults_cf2.h``, ``attitude_pid_controller.c``,
``pid.c`` and the legacy ``power_distribution`` of bitcraze/crazyflie-firmware):
the rate PID's output (int16 counts) reaches the motors through
:math:`m_i = T \mp r/2 \pm p/2 \pm y`; each count is a thrust of
:math:`T_{max}/65535` per motor (the firmware's battery compensation makes the
command linear in thrust), so roll and pitch make :math:`\sqrt 2\,k\,l` N m per
count and yaw :math:`4\,k\,k_m/k_f`.

References
----------
PX4-Autopilot 02e73e3b6f: ``src/modules/mc_att_control/mc_att_control_params.c``,
``src/modules/mc_rate_control/mc_rate_control_params.c``,
``src/modules/sensors/vehicle_angular_velocity/imu_gyro_parameters.c``,
``ROMFS/px4fmu_common/init.d/rc.mc_defaults`` (``IMU_GYRO_RATEMAX`` 800 on multicopters).
bitcraze/crazyflie-firmware 2c311078dd: ``src/platform/interface/platform_defaults_cf2.h``;
``src/modules/src/controller/attitude_pid_controller.c``, ``src/modules/src/pid.c``.

"""

import math

# PX4 main 02e73e3b6f, shipped defaults (roll, pitch, yaw).
PX4 = {
    'MC_ROLL_P': 4.0, 'MC_PITCH_P': 4.0, 'MC_YAW_P': 2.8,
    'MC_ROLLRATE_P': 0.15, 'MC_PITCHRATE_P': 0.15, 'MC_YAWRATE_P': 0.2,
    'MC_ROLLRATE_I': 0.2, 'MC_PITCHRATE_I': 0.2, 'MC_YAWRATE_I': 0.1,
    'MC_ROLLRATE_D': 0.003, 'MC_PITCHRATE_D': 0.003, 'MC_YAWRATE_D': 0.0,
    'MC_ROLLRATE_FF': 0.0, 'MC_PITCHRATE_FF': 0.0, 'MC_YAWRATE_FF': 0.0,
    'MC_ROLLRATE_K': 1.0, 'MC_PITCHRATE_K': 1.0, 'MC_YAWRATE_K': 1.0,
    'MC_RR_INT_LIM': 0.3, 'MC_PR_INT_LIM': 0.3, 'MC_YR_INT_LIM': 0.3,
    'MC_ROLLRATE_MAX': 220.0, 'MC_PITCHRATE_MAX': 220.0, 'MC_YAWRATE_MAX': 200.0,
    'IMU_GYRO_CUTOFF': 40.0, 'IMU_DGYRO_CUTOFF': 20.0, 'MC_YAW_TQ_CUTOFF': 2.0,
    'IMU_GYRO_RATEMAX': 800.0,
}
# bitcraze/crazyflie-firmware platform_defaults_cf2.h (roll, pitch, yaw), degrees and int16.
CRAZYFLIE = {
    'PID_ROLL_KP': 6.0, 'PID_PITCH_KP': 6.0, 'PID_YAW_KP': 6.0,
    'PID_ROLL_KI': 3.0, 'PID_PITCH_KI': 3.0, 'PID_YAW_KI': 1.0,
    'PID_ROLL_KD': 0.0, 'PID_PITCH_KD': 0.0, 'PID_YAW_KD': 0.35,
    'PID_ROLL_INTEGRATION_LIMIT': 20.0, 'PID_PITCH_INTEGRATION_LIMIT': 20.0,
    'PID_YAW_INTEGRATION_LIMIT': 360.0,
    'PID_ROLL_RATE_KP': 250.0, 'PID_PITCH_RATE_KP': 250.0, 'PID_YAW_RATE_KP': 120.0,
    'PID_ROLL_RATE_KI': 500.0, 'PID_PITCH_RATE_KI': 500.0, 'PID_YAW_RATE_KI': 16.7,
    'PID_ROLL_RATE_KD': 2.5, 'PID_PITCH_RATE_KD': 2.5, 'PID_YAW_RATE_KD': 0.0,
    'PID_ROLL_RATE_INTEGRATION_LIMIT': 33.3, 'PID_PITCH_RATE_INTEGRATION_LIMIT': 33.3,
    'PID_YAW_RATE_INTEGRATION_LIMIT': 166.7,
    'ATTITUDE_RATE': 500.0,  # Hz: the firmware's attitude and rate loops
}
# Which anchor flies which vehicle: the gains shipped for it.
VEHICLES = {'pid_px4': 'px4_sih', 'pid_crazyflie': 'crazyflie'}


def _axes(table, fmt):
    return [table[fmt.format(a)] for a in ('ROLL', 'PITCH', 'YAW')]


def period(name):
    """Give the loop period, in seconds, that anchor ``name``'s source flies at."""
    return 1.0 / (PX4['IMU_GYRO_RATEMAX'] if name == 'pid_px4' else CRAZYFLIE['ATTITUDE_RATE'])


def px4_defaults(model, normalizer=None):
    """
    Return PX4's default attitude and rate gains as :class:`~.baselines.BatchPid` keywords.

    ``model`` gives the inertia; ``normalizer`` (a
    :class:`~dtdo_attitude.core.px4.TorqueNormalizer`, PX4's SIH quadrotor by
    default) the moment of a normalized torque of 1 per axis.
    """
    from ..core.px4 import TorqueNormalizer

    scale = [abs(v) for v in (normalizer or TorqueNormalizer()).full_scale]  # N m per unit
    inertia = (model.ixx, model.iyy, model.izz)
    per = [s / j for s, j in zip(scale, inertia)]  # rad/s² per unit normalized torque

    def rate(fmt):  # PX4 multiplies P, I, D and FF by MC_*RATE_K
        return [g * k * p for g, k, p in zip(_axes(PX4, fmt), _axes(PX4, 'MC_{}RATE_K'), per)]

    limits = [PX4['MC_RR_INT_LIM'], PX4['MC_PR_INT_LIM'], PX4['MC_YR_INT_LIM']]
    return {'kp_att': _axes(PX4, 'MC_{}_P'), 'kp_rate': rate('MC_{}RATE_P'),
            'ki_rate': rate('MC_{}RATE_I'), 'kd_rate': rate('MC_{}RATE_D'),
            'kff_rate': rate('MC_{}RATE_FF'),
            'integrator_limit': [lim * p for lim, p in zip(limits, per)],
            'rate_limit': [math.radians(v) for v in _axes(PX4, 'MC_{}RATE_MAX')],
            'gyro_cutoff': PX4['IMU_GYRO_CUTOFF'], 'd_cutoff': PX4['IMU_DGYRO_CUTOFF'],
            'yaw_torque_cutoff': PX4['MC_YAW_TQ_CUTOFF'],
            'ref_rate_ff': 1.0}  # the benchmark's reference rates, as every controller gets


def crazyflie_defaults(model, airframe):
    """
    Return the Crazyflie firmware's PID gains as :class:`~.baselines.BatchCrazyfliePid` keywords.

    ``model`` and ``airframe`` (:class:`~dtdo_attitude.core.airframe.Airframe`)
    give the control units of one output count on this vehicle.
    """
    k = airframe.k_f * airframe.w_max ** 2 / 65535.0       # N per count and motor
    moment = [math.sqrt(2.0) * k * airframe.arm_length] * 2 + [4.0 * k * airframe.k_m
                                                               / airframe.k_f]
    unit = [m / (b * j) for m, b, j in zip(moment, model.beta,
                                           (model.ixx, model.iyy, model.izz))]
    c = CRAZYFLIE
    return {'kp_att': _axes(c, 'PID_{}_KP'), 'ki_att': _axes(c, 'PID_{}_KI'),
            'kd_att': _axes(c, 'PID_{}_KD'), 'att_i_limit': _axes(c, 'PID_{}_INTEGRATION_LIMIT'),
            'kp_rate': _axes(c, 'PID_{}_RATE_KP'), 'ki_rate': _axes(c, 'PID_{}_RATE_KI'),
            'kd_rate': _axes(c, 'PID_{}_RATE_KD'),
            'rate_i_limit': _axes(c, 'PID_{}_RATE_INTEGRATION_LIMIT'), 'unit': unit,
            'ref_rate_ff': 1.0}
