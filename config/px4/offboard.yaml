# Layer on an airframe file when the controller flies a PX4 vehicle through px4_bridge:
#   controller --ros-args --params-file config/airframes/px4_sih.yaml \
#                         --params-file config/px4/offboard.yaml
# Override, with its reason: the loop through uXRCE-DDS (odometry -> agent -> px4_bridge ->
# controller tick -> px4_bridge -> agent -> PX4's allocator) adds a delay between a torque
# command and its moment that the airframe's physics do not hold. The gains: auto design
# for 3 ms (the airframe file's default) lost SIH in offboard on 2 of 2 SITL flights;
# designed for 30 ms it held (docs/px4.md, `dtdo bench px4`). 30 ms was the best of 20 and
# 30 ms over single SITL flights, not a measurement of this machine's loop.
/**:
  ros__parameters:
    model: {input_delay: 0.03}
