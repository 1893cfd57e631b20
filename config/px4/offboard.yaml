# Layer on an airframe file when the controller flies a PX4 vehicle through px4_bridge:
#   controller --ros-args --params-file config/airframes/px4_sih.yaml \
#                         --params-file config/px4/offboard.yaml
# Overrides, with their reasons (flown on PX4 SITL SIH, `dtdo bench px4`, docs/px4.md):
# - model.input_delay 30 ms: the loop through uXRCE-DDS (odometry -> agent -> px4_bridge ->
#   controller tick -> px4_bridge -> agent -> PX4's allocator) delays a torque command's
#   moment more than the airframe's physics say. Designed for the file's 3 ms the controller
#   lost SIH on both flights that tried it. 30 ms flew better than 20 ms; it is not a
#   measurement of the loop.
# - state_timeout 0.1 s: SIH's odometry, its stamps mapped onto our clock (ClockMap), reached
#   50-80 ms of age 66 times in one flight on this 2-core machine; each was zero torque with
#   the fault acting and (before warm_restart) a cold observer, and that flight was lost.
#   The prediction flies such a sample. 0.25 s was tried: on a starved machine the
#   controller then flew on stamps 250-350 ms old and lost the vehicle before the fault.
#   PX4's own failsafe (COM_OF_LOSS_T) takes over if the controller stops.
# - gains: manual. The auto design's margins count neither measurement noise nor PX4's
#   allocator, and on SITL both decided the result:
#   * lag_compensation 0.001 (off): the design's 0.7 inverts SIH's 50 ms motors and turned
#     the 100 Hz odometry's noise into a torque alternating tick to tick (38-50 Hz, 0.7 N m
#     std in roll); off, the wave is tracked 4-5x tighter (at 250 Hz, below, where SIH's
#     motors are the 50 ms they say, 0.5 was worse too: 0.044-0.047 rad in roll);
#   * yaw poles 0.99 (a1, zeta; per 10 ms, at 100 Hz), roll and pitch 0.95 as the design's:
#     after a rotor fault PX4's allocator turns yaw torque into roll and pitch (a normalized
#     yaw of 1 also made 0.5 N m of roll), and a yaw loop as fast as roll banged its limit
#     and kept roll and pitch oscillating at 1 Hz (0.1-0.35 rad); slower, yaw never reached
#     its limit;
#   * observer.bandwidth 6 Hz: with the lag compensation off, the faster Q-filter held the
#     fault best of 1, 2 and 6 Hz;
#   * command_limit: the design's for SIH's rotors (control units; 1.96 / 1.96 / 0.196 N m).
# - sample_period 4 ms (250 Hz): SIH steps its motors' first-order lag only when a new
#   actuator_outputs arrives (simulator_sih/sih.cpp, read_motors: u += dt / SIH_T_TAU (u_sp - u)
#   with dt SIH's own 4 ms step), and PX4's allocator publishes one per torque setpoint. At
#   100 Hz setpoints SIH's 50 ms motors act as about 0.12 s (0.05 * 10 / 4; an excited flight's
#   likelihood was lowest at 0.10 s); at SIH's own 250 Hz as 50 ms. Seven flights at 250 Hz
#   (yaw poles 0.996, below) held the rotor fault at 0.013-0.017 / 0.012-0.014 / 0.021-0.041
#   rad, ten at 100 Hz at 0.017-0.026 / 0.015-0.023 / 0.017-0.034 (docs/px4.md; an eleventh
#   was lost to stale stamps on a loaded machine). Those flew the 100 Hz poles' time
#   constants (0.95 and 0.99 per 10 ms are 0.9797 and 0.996 per 4 ms).
# - yaw poles 0.994 per 4 ms (0.985 per 10 ms), a little faster than the 0.99 per 10 ms
#   (0.996) above: at 0.996 yaw held 0.021-0.041 rad after the fault; at 0.992 0.009 but roll
#   went to 0.019-0.022; at 0.994 (roll and pitch 0.9797) six flights held 0.015-0.017 /
#   0.011-0.014 / 0.014-0.018.
# - roll and pitch poles 0.96 per 4 ms (0.90 per 10 ms), faster than the 100 Hz file's:
#   roll after the fault 0.014-0.017 at 0.975 (four flights), 0.013-0.014 at 0.97 (three),
#   0.011-0.014 at 0.96 (five: 0.011-0.014 / 0.010-0.013 / 0.012-0.017, PX4's own
#   controller 0.057 / 0.039 / 0.073 in two of them), no better at 0.95 or 0.94 (two each).
# - joint_limit false: PX4's allocator mixes the torque setpoint and desaturates it with its
#   own model of the rotors (CA_*; after this bench's fault, a model that is wrong about rotor
#   1). With the controller's own joint limit on as well, yaw after the fault was 0.028-0.035
#   rad in three flights, against 0.017 in two without (roll and pitch alike): the controller
#   cut yaw that PX4 would have flown. The torque is still limited per axis (command_limit).
# Chosen over about sixty SITL flights of the bench's own scenario; PX4's controller in
# the same bench flies its shipped gains, untuned.
/**:
  ros__parameters:
    sample_period: 0.004
    model: {input_delay: 0.03}
    state_timeout: 0.1
    gains: manual
    a1: [-0.96, -0.96, -0.994]
    zeta: [-0.96, -0.96, -0.994]
    lag_compensation: 0.001
    observer: {bandwidth: 6.0}
    command_limit: [6.936718, 6.936718, 0.1962]
    joint_limit: false
