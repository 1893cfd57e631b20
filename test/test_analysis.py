"""Tests of bag analysis and its CLI on the demo's fixture bag."""

import json
import os
import shutil

import numpy as np
import pytest

from dtdo_attitude.analysis import metrics
from dtdo_attitude.bags import analyze as analysis
from dtdo_attitude.bags.mcap_io import BagWriter
from dtdo_attitude.cli import main
from dtdo_attitude.core.exceptions import BagError

HERE = os.path.dirname(os.path.abspath(__file__))
FIXTURE = os.path.join(HERE, 'fixtures', 'demo_bag')
RECORDED = os.path.join(HERE, 'fixtures', 'demo_bag_metrics.json')


def test_fixture_is_small():
    size = sum(os.path.getsize(os.path.join(FIXTURE, f)) for f in os.listdir(FIXTURE))
    assert size < 600_000


def test_analyze_gives_the_metrics_of_the_run_that_recorded_the_bag():
    with open(RECORDED, encoding='utf-8') as fh:
        recorded = json.load(fh)
    got = analysis.compute_metrics(analysis.load(FIXTURE)).to_dict()
    assert metrics.differences(got, recorded) == []
    assert got['scenario'] == 'paper' and got['plant'] == 'continuous'
    assert 1.0 < got['fault_time'] < 1.4 and not got['diverged']


def test_analyze_reads_the_mcap_file_directly_too():
    mcap = os.path.join(FIXTURE, 'bag_0.mcap')
    a = analysis.compute_metrics(analysis.load(mcap)).to_dict()
    b = analysis.compute_metrics(analysis.load(FIXTURE)).to_dict()
    assert a == b


def test_cli_analyze_writes_json_and_all_figures(tmp_path, capsys):
    assert main(['analyze', FIXTURE, '--out', str(tmp_path), '--json', '-']) == 0
    out = json.loads(capsys.readouterr().out)
    assert metrics.differences(out, json.load(open(RECORDED))) == []
    assert {'attitude.png', 'tracking_error.png', 'disturbance_estimate.png', 'commands.png',
            'tick_period.png', 'metrics.json'} <= set(os.listdir(tmp_path))


def test_fault_time_override():
    m = analysis.compute_metrics(analysis.load(FIXTURE), fault_time=2.0)
    assert m.fault_time == 2.0


def _partial_bag(tmp_path, topics):
    """Copy only some topics of the fixture into a new bag."""
    from mcap.reader import make_reader
    w = BagWriter(str(tmp_path / 'partial'))
    with open(os.path.join(FIXTURE, 'bag_0.mcap'), 'rb') as fh:
        reader = make_reader(fh)
        for schema, channel, msg in reader.iter_messages(topics=topics):
            if channel.topic not in w.topics:
                w.add_topic(channel.topic, schema.name)
            w.write(channel.topic, msg.data, msg.log_time, msg.publish_time)
    w.close()
    return str(tmp_path / 'partial')


def test_bag_with_some_topics_missing_still_analyzes_and_says_what_is_missing(tmp_path, capsys):
    path = _partial_bag(tmp_path, ['/dtdo_controller/tracking_error', '/attitude_reference'])
    assert main(['analyze', path, '--json', '-', '--out', str(tmp_path / 'fig')]) == 0
    cap = capsys.readouterr()
    assert 'not in the bag (skipped)' in cap.err and 'quad_plant_sim/true_disturbance' in cap.err
    d = json.loads(cap.out)
    assert d['rms_estimation_error_post_fault'] is None and d['fault_time'] is None
    assert d['rms_error_pre_fault'] is not None


@pytest.mark.parametrize('make,match', [
    (lambda p: p.write_bytes(b'hello'), 'not an MCAP file'),
    (lambda p: p.write_bytes(open(os.path.join(FIXTURE, 'bag_0.mcap'), 'rb').read()[:20]),
     'not a readable MCAP bag'),
])
def test_bad_files_give_one_error_line_and_exit_2(tmp_path, capsys, make, match):
    p = tmp_path / 'x.mcap'
    make(p)
    assert main(['analyze', str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and match in err and 'Traceback' not in err


def test_truncated_fixture_still_analyzes(tmp_path):
    data = open(os.path.join(FIXTURE, 'bag_0.mcap'), 'rb').read()
    p = tmp_path / 'cut.mcap'
    p.write_bytes(data[:len(data) * 2 // 3])
    m = analysis.compute_metrics(analysis.load(str(p)))
    assert 0.5 < m.duration < 2.4


def test_bag_without_the_needed_topics_is_rejected(tmp_path, capsys):
    path = _partial_bag(tmp_path, ['/imu'])
    assert main(['analyze', path]) == 2
    assert 'no /dtdo_controller/tracking_error topic' in capsys.readouterr().err


def test_needed_topic_of_an_unexpected_type_is_rejected(tmp_path, capsys):
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message
    w = BagWriter(str(tmp_path / 'odd'))
    w.add_topic('/dtdo_controller/tracking_error', 'geometry_msgs/msg/WrenchStamped')
    w.write('/dtdo_controller/tracking_error', serialize_message(WrenchStamped()), 1)
    w.close()
    assert main(['analyze', str(tmp_path / 'odd')]) == 2
    err = capsys.readouterr().err
    assert 'has type geometry_msgs/msg/WrenchStamped, expected' in err


def test_topic_of_an_unknown_type_without_schema_is_rejected(tmp_path, capsys):
    from mcap.writer import Writer
    p = tmp_path / 'noschema.mcap'
    with open(p, 'wb') as fh:
        w = Writer(fh)
        w.start(profile='ros2')
        ch = w.register_channel('/dtdo_controller/tracking_error', 'cdr', 0)
        w.add_message(ch, log_time=1, data=b'\x00\x01\x00\x00', publish_time=1)
        w.finish()
    assert main(['analyze', str(p)]) == 2
    assert 'unknown type' in capsys.readouterr().err


def test_missing_bag_path(capsys):
    assert main(['analyze', '/no/such/bag']) == 2
    assert 'no such bag file or directory' in capsys.readouterr().err
    with pytest.raises(BagError):
        analysis.load('/no/such/bag')


def test_copy_of_fixture_dir_analyzes_identically(tmp_path):
    dst = tmp_path / 'copy'
    shutil.copytree(FIXTURE, dst)
    assert metrics.differences(analysis.compute_metrics(analysis.load(str(dst))).to_dict(),
                               json.load(open(RECORDED))) == []


def test_recorded_figures_are_compared_to_their_tolerances_never_exactly():
    with open(RECORDED, encoding='utf-8') as fh:
        recorded = json.load(fh)
    blas = dict(recorded, spectral_radius=recorded['spectral_radius'] + 8e-9)  # another BLAS
    assert metrics.differences(blas, recorded) == []
    moved = dict(recorded, spectral_radius=recorded['spectral_radius'] + 1e-3)
    assert [k for k, _, _ in metrics.differences(moved, recorded)] == ['spectral_radius']
    rms = dict(recorded, rms_error_post_fault=[v * (1 + 1e-6) for v in
                                               recorded['rms_error_post_fault']])
    assert [k for k, _, _ in metrics.differences(rms, recorded)] == ['rms_error_post_fault']
    assert metrics.differences(dict(recorded, diverged=True), recorded)[0][0] == 'diverged'


def test_no_test_compares_metrics_or_figures_with_exact_equality():
    # A recorded figure out of an eigenvalue, a solve or a reduction is compared to a stated
    # tolerance (metrics.differences, pytest.approx), never with ==: a suite green on one BLAS
    # build only is red for everyone else.
    import ast
    import glob

    def exact(side):
        if isinstance(side, ast.Call) and isinstance(side.func, ast.Attribute):
            return side.func.attr in ('to_dict', 'load')  # a metrics dict, a recorded JSON
        if isinstance(side, ast.Attribute):
            return side.attr == 'spectral_radius'
        return isinstance(side, ast.Subscript) and isinstance(side.slice, ast.Constant) and \
            side.slice.value == 'spectral_radius'
    offenders = []
    for path in glob.glob(os.path.join(HERE, 'test_*.py')):
        tree = ast.parse(open(path, encoding='utf-8').read())
        for node in ast.walk(tree):
            if isinstance(node, ast.Compare) and any(isinstance(op, ast.Eq) for op in node.ops):
                sides = [node.left, *node.comparators]
                approx = any(isinstance(s, ast.Call) and 'approx' in ast.unparse(s.func)
                             for s in sides)
                if not approx and any(exact(side) for side in sides):
                    offenders.append(f'{os.path.basename(path)}:{node.lineno}: '
                                     f'{ast.unparse(node)[:80]}')
    assert offenders == []


@pytest.mark.parametrize('target', ['dir', 'file'])
def test_demo_bag_opens_with_rosbags_and_mcap_ros2_with_the_recorded_counts(target):
    from pathlib import Path

    import yaml
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader

    meta = yaml.safe_load(open(os.path.join(FIXTURE, 'metadata.yaml')))
    reported = {t['topic_metadata']['name']: (t['topic_metadata']['type'], t['message_count'])
                for t in meta['rosbag2_bagfile_information']['topics_with_message_count']}
    assert reported['/imu'][0] == 'sensor_msgs/msg/Imu'
    assert reported['/torque_command'][0] == 'geometry_msgs/msg/WrenchStamped'
    path = Path(FIXTURE) if target == 'dir' else Path(FIXTURE) / 'bag_0.mcap'
    with AnyReader([path]) as reader:
        counts = {}
        for conn, _, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == '/torque_command':
                msg = reader.deserialize(raw, conn.msgtype)
                assert msg.header.frame_id == 'base_link' and msg.wrench.force.x == 0.0
        types = {c.topic: c.msgtype for c in reader.connections}
    assert {t: (types[t], n) for t, n in counts.items()} == \
        {t: v for t, v in reported.items() if v[1] > 0}
    decoded = {}
    for m in read_ros2_messages(os.path.join(FIXTURE, 'bag_0.mcap')):
        decoded[m.channel.topic] = decoded.get(m.channel.topic, 0) + 1
    assert decoded == counts


def test_demo_bag_imu_angular_velocity_is_the_body_rate_of_its_orientation():
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = os.path.join(FIXTURE, 'bag_0.mcap')
    quats, rates, stamps = [], [], []
    with open(path, 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages(topics=['/imu']):
            o, w = msg.orientation, msg.angular_velocity
            quats.append((o.w, o.x, o.y, o.z))
            rates.append((w.x, w.y, w.z))
            stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
    q, w, t = np.array(quats), np.array(rates), np.array(stamps)
    assert len(t) > 1000 and np.max(np.abs(w)) > 0.3  # the erf makes the vehicle move
    # Body rate from orientations 20 samples (about 20 ms) apart: 2 vec(conj(q_k) q_k+20) / dt
    # (FLU, world -> body); the stamps are publish times, so single-sample differences are
    # dominated by timer jitter.
    lag = 20
    a, b = q[:-lag], q[lag:]
    rel = np.stack([a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] - a[:, 2] * b[:, 3] + a[:, 3] * b[:, 2],
                    a[:, 0] * b[:, 2] + a[:, 1] * b[:, 3] - a[:, 2] * b[:, 0] - a[:, 3] * b[:, 1],
                    a[:, 0] * b[:, 3] - a[:, 1] * b[:, 2] + a[:, 2] * b[:, 1] - a[:, 3] * b[:, 0]],
                   axis=1)
    sign = np.sign(np.sum(a * b, axis=1))[:, None]
    dt = (t[lag:] - t[:-lag])[:, None]
    derived = 2.0 * sign * rel / dt
    mean = np.array([w[k:k + lag + 1].mean(axis=0) for k in range(len(a))])
    err = np.max(np.abs(derived - mean), axis=1)
    assert np.median(err) < 0.02 and np.percentile(err, 90) < 0.02, np.percentile(err, [50, 90])


def test_a_truncated_bag_is_recovered_into_one_that_rosbags_and_mcap_open(tmp_path, capsys):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    data = open(os.path.join(FIXTURE, 'bag_0.mcap'), 'rb').read()
    cut = tmp_path / 'cut'
    cut.mkdir()
    # SIGKILL mid-chunk, post-fault: after the plant's 1 Hz diagnostics that carry the fault's
    # onset (the fixture's second, at 1.97 s of 2.58; a cut at 4/5 missed it by 20 ms).
    (cut / 'cut_0.mcap').write_bytes(data[:len(data) * 9 // 10])
    assert main(['analyze', str(cut / 'cut_0.mcap'), '--json', str(tmp_path / 'm.json')]) == 0
    assert 'dtdo bag recover' in capsys.readouterr().err
    with pytest.raises(Exception):                                  # the default reader fails
        with open(cut / 'cut_0.mcap', 'rb') as fh:
            list(make_reader(fh).iter_messages())
    assert main(['bag', 'recover', str(cut / 'cut_0.mcap'), '--out', str(tmp_path / 'fixed')]) == 0
    fixed = tmp_path / 'fixed'
    with open(fixed / 'fixed_0.mcap', 'rb') as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        n_mcap = sum(1 for _ in reader.iter_messages())
    assert summary is not None and n_mcap == summary.statistics.message_count > 1000
    with AnyReader([fixed]) as reader:
        assert sum(c.msgcount for c in reader.connections) == n_mcap  # exact: counts
        assert {c.topic for c in reader.connections} >= {'/imu', '/torque_command'}
    partial = analysis.compute_metrics(analysis.load(str(cut / 'cut_0.mcap')))
    whole = analysis.compute_metrics(analysis.load(str(fixed)))
    assert partial.fault_time is not None and partial.duration > partial.fault_time + 0.5
    assert whole.rms_error_post_fault == pytest.approx(partial.rms_error_post_fault, rel=1e-12)


def test_recovering_a_non_bag_is_one_error_line(tmp_path, capsys):
    p = tmp_path / 'x.mcap'
    p.write_bytes(b'not an mcap file at all')
    assert main(['bag', 'recover', str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'not an MCAP file' in err


def test_the_controller_started_with_every_parameter_it_declared_whichever_event_came_first():
    # A node declares each parameter in an event of its own; the recorder's snapshot
    # declares them all again. A bag whose first controller event held one parameter read
    # as the defaults (an identification then fitted the wrong actuator).
    from types import SimpleNamespace

    from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterValue

    from dtdo_attitude.bags.mcap_io import TopicData

    def param(name, value):
        return ParameterMsg(name=name, value=ParameterValue(type=3, double_value=value))

    def event(node, new=(), changed=()):
        return SimpleNamespace(node=node, new_parameters=list(new),
                               changed_parameters=list(changed))

    raw = [event('/dtdo_controller', [param('rotor.k_f', 5.57e-6)]),
           event('/quad_plant_sim', [param('model.ixx', 9.0)]),
           event('/dtdo_controller', [param('model.ixx', 0.00584), param('rotor.k_f', 5.57e-6)]),
           event('/dtdo_controller', changed=[param('model.ixx', 0.02)])]  # later: a change
    events = TopicData('rcl_interfaces/msg/ParameterEvent', np.arange(4) * 10, np.arange(4),
                       raw=raw)
    assert analysis.declared_parameters(events, '/dtdo_controller') == {
        'rotor.k_f': 5.57e-6, 'model.ixx': 0.00584}
    assert analysis.declared_parameters(None, '/dtdo_controller') == {}
    run = analysis.BagRun('x', {'/parameter_events': events}, 0)
    values = run.controller_values()
    assert values['rotor.k_f'] == 5.57e-6 and values['model.ixx'] == 0.00584
