# The paper's vehicle (Table 1): l = 0.2 m, Ixx = Iyy = 0.03, Izz = 0.04 kg m^2, Kd = 0.4,
# T0 = 0.01 s, actuators that act instantly. No rotor model: quad_plant_sim flies it as the
# continuous model, `dtdo sim --airframe paper` as the paper's Euler model.
# Usage: ros2 run dtdo_attitude controller --ros-args --params-file paper.yaml (and quad_plant_sim).
# Physics, and one override with its reason: the paper gives no actuator limit and this vehicle
# has no rotor model to derive one from (gains: auto takes command_limit as given).
/**:
  ros__parameters:
    sample_period: 0.01
    model: {arm_length: 0.2, ixx: 0.03, iyy: 0.03, izz: 0.04, drag_coefficient: 0.4,
            motor_time_constant: 0.0}
    # The paper gives no actuator limit; 30 control units is the benchmark's (BENCHMARKS.md),
    # far above what the paper scenario commands, so its results are unchanged.
    command_limit: [30.0, 30.0, 30.0]
