# AscTec Hummingbird, 0.5 kg, X frame, fast motors (5 ms).
# Sources: RotorPy hummingbird_params (rotorpy 3.0.0, rotorpy/vehicles/hummingbird_params.py),
# which cite the UNM thesis at digitalrepository.unm.edu (ece_etds 1189) and IEEE 7991501:
# mass 0.5 kg, Ixx 3.65e-3, Iyy 3.68e-3, Izz 7.03e-3 kg m^2, arm 0.17 m,
# k_eta 5.57e-6 N/(rad/s)^2, k_m 1.36e-7 N m/(rad/s)^2, tau_m 0.005 s, 0..1500 rad/s.
# Physics only: the controller designs its gains and command limit from these (gains: auto,
# the node's default); `dtdo design --airframe hummingbird` prints the design and its margins.
/**:
  ros__parameters:
    sample_period: 0.01
    plant: rigid_body
    model: {arm_length: 0.17, ixx: 0.00365, iyy: 0.00368, izz: 0.00703,
            motor_time_constant: 0.005}
    airframe: {mass: 0.5, geometry: x}
    rotor: {k_f: 5.57e-06, k_m: 1.36e-07, w_min: 0.0, w_max: 1500.0,
            directions: [1.0, -1.0, 1.0, -1.0]}
