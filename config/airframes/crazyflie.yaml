# Bitcraze Crazyflie 2.x, about 30 g, X frame, brushed motors.
# Sources:
#  - mass, inertia, arm, k_f (k_eta), k_m, rotor speed limits: RotorPy crazyflie_params
#    (rotorpy 3.0.0, rotorpy/vehicles/crazyflie_params.py), after J. Foerster,
#    "System Identification of the Crazyflie 2.0 Nano Quadrocopter", ETH 2015.
#  - motor time constant 0.072 s: J. Eschmann, D. Albani, G. Loianno, "Data-Driven System
#    Identification of Quadrotors Subject to Motor Delays", IROS 2024 (arXiv:2404.07837),
#    the value RotorPy also uses.
# Physics only: the controller designs its gains and command limit from these (gains: auto,
# the node's default); `dtdo design --airframe crazyflie` prints the design and its margins.
/**:
  ros__parameters:
    sample_period: 0.01
    plant: rigid_body
    model: {arm_length: 0.043, ixx: 1.43e-05, iyy: 1.43e-05, izz: 2.89e-05,
            motor_time_constant: 0.072}
    airframe: {mass: 0.03, geometry: x}
    rotor: {k_f: 2.3e-08, k_m: 7.8e-10, w_min: 0.0, w_max: 2500.0,
            directions: [1.0, -1.0, 1.0, -1.0]}
