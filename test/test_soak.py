"""
A randomized fault-injection soak of the live loop (40 s): no violation, no dead node.

The driver (dtdo_attitude.ros.soak) throws corrupt Imu and reference messages,
stamps on other clocks, Imu gaps up to 1 s, valid and invalid parameter changes
and the plant's services at the running controller, which runs in its own process;
``dtdo bench soak --minutes N`` runs the same for longer.
"""


from dtdo_attitude.ros.soak import run_soak


def test_a_randomized_soak_keeps_the_invariant():
    r = run_soak(40.0, seed=3)
    assert r['dead_nodes'] == 0, r['dead']
    assert r['torque_violations'] == 0 and r['max_torque_ratio'] <= 1.0 + 1e-9
    # On failure: the first violation's trace, and whether the harness starved the loop (the
    # plant's physics thread stalled or rebased, the controller missed ticks).
    assert r['error_violations'] == 0, (r['max_valid_error'], r['events'],
                                        r.get('first_violation'), r['plant_physics'],
                                        r['plant_command_timeouts'],
                                        {k: v for k, v in r.items() if 'miss' in k})
    assert r['error_checks'] > 300 and r['torques'] > 2000  # most of 40 s at 100 Hz
    assert sum(r['events'].values()) >= 15   # it really threw things at the loop
    # The controller ran as its own process, as ros2 run starts it, and left cleanly on
    # SIGINT; its figures came from its /diagnostics, every tick of the run counted.
    assert r['controller_exit_code'] == 0
    # Every torque the driver received once the controller flew was a tick the diagnostics
    # counted (their statistics start at the first flying tick; their last message is at most
    # a second old), however late the process started on a loaded machine.
    assert r['ticks'] >= r['torques_flying'] - 250, (
        r['ticks'], r['torques_flying'], r['torques'], r['first_flight_s'],
        r['imu_dropped'], r['reference_dropped'], r['stale_events'])
    assert r['tick_p50_ms'] <= r['tick_p99_ms'] <= r['tick_max_ms']
    assert r['machine_floor']['periods'] > 2000
