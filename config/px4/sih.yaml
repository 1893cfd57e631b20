# Layer third, after the airframe file and config/px4/offboard.yaml, when the controller flies
# PX4 SITL's SIH quadrotor through px4_bridge (`dtdo bench px4` does):
#   controller --ros-args --params-file config/airframes/px4_sih.yaml \
#     --params-file config/px4/offboard.yaml --params-file config/px4/sih.yaml
# SIH as flown through PX4, not its parameters (config/airframes/px4_sih.yaml keeps those);
# measured on SITL (docs/px4.md, "PX4's own log at full rate"). Not for another vehicle.
# - model.motor_time_constant 0.125 s (SIH_T_TAU is 0.05): PX4's log at full rate (the
#   bench's SDLOG_PROFILE 139), SIH's truth against the moment of its motors' commands over
#   the waves, fits a first-order lag of 125 ms at unity gain (1.05 / 1.00 / 1.03, residual
#   0.31 / 0.31 / 0.55). SIH steps its 50 ms lag only on a step with a new actuator_outputs,
#   and 36% of its 4 ms steps get none (PX4's uxrce_dds_client reads our setpoints only when
#   a topic it sends updates): about 80 ms, unevenly. The rest of the fit is not explained.
# - What is left after the fault (0.007-0.009 rad in roll) is SIH's gyro noise, not this
#   file: docs/px4.md, "What keeps ours from 2e-3".
# - a1, zeta 0.95 / 0.95 / 0.98 per 4 ms (offboard.yaml's 0.96 / 0.96 / 0.994 are for the
#   50 ms model): with the slower motor model the yaw loop no longer bangs its limit.
# Eight flights of each, in turn (`dtdo bench px4 --no-native`), RMS rad after the rotor
# fault; this file against the two files alone:
#   on the odometry, roll / pitch / yaw: 0.0067-0.0091 / 0.0040-0.0068 / 0.0030-0.0045
#     against 0.0106-0.0165 / 0.0077-0.0157 / 0.0147-0.0184 (no flight overlaps);
#   on SIH's truth, roll / pitch medians 0.014 / 0.021 against 0.016 / 0.027; EKF2's
#     estimate, which both fly on, was 0.01-0.05 off the truth in both (docs/px4.md).
/**:
  ros__parameters:
    model: {motor_time_constant: 0.125}
    a1: [-0.95, -0.95, -0.98]
    zeta: [-0.95, -0.95, -0.98]
