# Layer third, after the airframe file and config/px4/offboard.yaml, when the controller flies
# PX4 SITL's SIH quadrotor through px4_bridge (`dtdo bench px4` does):
#   controller --ros-args --params-file config/airframes/px4_sih.yaml \
#     --params-file config/px4/offboard.yaml --params-file config/px4/sih.yaml
# SIH as the controller sees it through the bridge, measured on SITL (docs/px4.md, "The
# model's inertia"); not the airframe's physics, which config/airframes/px4_sih.yaml keeps:
# - model.ixx, model.iyy 0.05 kg m^2, twice SIH's 0.025 (SIH_IXX, SIH_IYY): a model heavier
#   than the vehicle commands more torque per radian. PX4's allocator turns the normalized
#   torque into exactly SIH's N m (its log before the fault: 2.828 N m per unit in roll and
#   pitch, 0.400 in yaw, correlation 1.000); the rest of the way (SIH's clock behind ours on
#   a loaded machine, its motor lag stepped per actuator_outputs, PX4's estimate) answers it
#   like a slower vehicle. Roll / pitch after the fault on the odometry, median of four
#   flights each: 0.0098 / 0.0086 at 0.025, 0.0061 / 0.0035 at 0.05 (six flights
#   0.0055-0.0069 / 0.0032-0.0038), 0.0070 / 0.0040 at 0.0375 (three). model.izz 0.06 (twice
#   SIH's) held yaw at 0.007-0.011 (0.012-0.015 at 0.03) and roll and pitch no better (three
#   flights); izz stays SIH's.
# - Not for a vehicle whose torque arrives as modelled: the same loop simulated on a vehicle
#   of 0.025 (bench/liveloop.py: 100 Hz odometry with 9 ms jitter, 30 ms to the torque)
#   holds 1.9 mrad at 0.025 and 0.8 at 0.0375, and loses it at 0.05.
/**:
  ros__parameters:
    model: {ixx: 0.05, iyy: 0.05}
