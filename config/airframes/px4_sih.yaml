# PX4 SIH quadrotor X (airframe 10040_sihsim_quadx), the simulator's parameter defaults:
#   SIH_MASS 1.0 kg; SIH_IXX, SIH_IYY, SIH_IZZ 0.025, 0.025, 0.030 kg m^2;
#   SIH_L_ROLL = SIH_L_PITCH = 0.2 m (so 0.2 * sqrt(2) = 0.2828 m centre to rotor);
#   SIH_T_MAX 5.0 N per rotor, SIH_Q_MAX 0.1 N m per rotor, SIH_T_TAU 0.05 s
#   (PX4 src/modules/simulation/simulator_sih/sih_params.yaml).
# SIH's thrust is linear in the motor signal; here it is k_f w^2 with w_max = 1000 rad/s, so
# k_f = SIH_T_MAX / w_max^2 = 5e-6 and k_m = SIH_Q_MAX / w_max^2 = 1e-7 (RotorPy's
# px4_sihsim_quadx_params makes the same choice).
# Physics only: the controller designs its gains and command limit from these (gains: auto,
# the node's default); `dtdo design --airframe px4_sih` prints the design and its margins.
/**:
  ros__parameters:
    sample_period: 0.01
    plant: rigid_body
    model: {arm_length: 0.28284271247461906, ixx: 0.025, iyy: 0.025, izz: 0.03,
            motor_time_constant: 0.05}
    airframe: {mass: 1.0, geometry: x}
    rotor: {k_f: 5.0e-06, k_m: 1.0e-07, w_min: 0.0, w_max: 1000.0,
            directions: [1.0, -1.0, 1.0, -1.0]}
