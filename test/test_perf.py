"""Tests of the speed-measurement helpers in ``dtdo_attitude.bench.perf`` (figures, not speed)."""

from dtdo_attitude.bench.perf import sleep_loop_jitter


def test_the_machine_floor_reports_every_period_of_its_sleep_loop():
    r = sleep_loop_jitter(seconds=0.3, period=0.01)
    assert r['periods'] == 29 and r['period_ms'] == 10.0
    # sleeps to absolute deadlines: the periods average the period whatever the wake-ups did
    assert r['p50_ms'] <= r['p99_ms'] <= r['max_ms']
    assert 0 <= r['late_over_1_5_periods'] <= r['periods']
