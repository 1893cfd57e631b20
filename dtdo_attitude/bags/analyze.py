"""
Metrics and figures from a recorded bag (the same metrics JSON as the simulator).

Time origin: the first ``attitude_reference`` stamp (the reference trajectory's
t = 0). The fault time comes from the plant's ``/diagnostics``
(``fault.onset_stamp``) unless given. Tracking error: the controller's
``tracking_error`` topic (X1 - X1d at each tick); estimation error: the
plant's ``true_disturbance`` interpolated at the estimate stamps, minus the
estimate.
"""

import os
from dataclasses import dataclass, field

import numpy as np

from ..analysis import metrics as metrics_mod
from ..bags.mcap_io import read_topics
from ..core.exceptions import BagError
from ..params.table import CONTROLLER_PARAMETERS
from ..core.defaults import DIVERGENCE_BOUND

TOPICS = {
    'reference': 'attitude_reference', 'error': 'dtdo_controller/tracking_error',
    'estimate': 'dtdo_controller/disturbance_estimate', 'torque': 'torque_command',
    'truth': 'quad_plant_sim/true_disturbance', 'attitude': 'quad_plant_sim/attitude',
    'inputs': 'dtdo_controller/loop_inputs', 'imu': 'imu',
    'sysid': 'dtdo_controller/sysid_excitation', 'applied': 'quad_plant_sim/applied_torque',
    'diagnostics': '/diagnostics', 'parameters': '/parameter_events'}
REQUIRED = ('error',)
_V3 = 'geometry_msgs/msg/Vector3Stamped'
TYPES = {'reference': _V3, 'error': _V3, 'estimate': _V3, 'truth': _V3, 'attitude': _V3,
         'sysid': _V3,
         'torque': 'geometry_msgs/msg/WrenchStamped',
         'applied': 'geometry_msgs/msg/WrenchStamped', 'inputs': 'std_msgs/msg/Int64MultiArray',
         'imu': 'sensor_msgs/msg/Imu',
         'diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
         'parameters': 'rcl_interfaces/msg/ParameterEvent'}


def _name(namespace, rel):
    return rel if rel.startswith('/') else f'{namespace.rstrip("/")}/{rel}'


def parameter_value(value):
    """Return the Python value of a decoded rcl_interfaces/ParameterValue."""
    fields = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value',
              5: 'byte_array_value', 6: 'bool_array_value', 7: 'integer_array_value',
              8: 'double_array_value', 9: 'string_array_value'}
    f = fields.get(value.type)
    v = getattr(value, f) if f else None
    return tuple(v) if isinstance(v, (list, tuple)) else v


def node_parameters(events, node, changes_only=False):
    """
    Return ``[(log_ns, {name: value})]`` for ``node`` from /parameter_events, in order.

    Only what changes is kept: the recorder's snapshot of a node's parameters
    (:mod:`dtdo_attitude.ros.param_snapshot`) repeats the values its own events
    already gave, and is then no change at all. With ``changes_only`` the
    declarations (``new_parameters``: the node's start, whenever the recorder
    logged them; :func:`declared_parameters`) are not events either.
    """
    out, state = [], {}
    if events is None:
        return out
    for log, ev in sorted(zip(events.log_ns, events.raw), key=lambda pair: int(pair[0])):
        if ev.node != node:
            continue
        declared = {p.name: parameter_value(p.value) for p in ev.new_parameters}
        changes = {p.name: parameter_value(p.value) for p in ev.changed_parameters}
        if changes_only:
            state.update(declared)
        else:
            changes = {**declared, **changes}
        changes = {k: v for k, v in changes.items() if k not in state or state[k] != v}
        if changes:
            state.update(changes)
            out.append((int(log), changes))
    return out


def declared_parameters(events, node):
    """
    Return ``{name: value}`` as ``node`` declared its parameters at its start.

    From /parameter_events: a node declares each parameter in an event of its own as it
    starts, and the recorder's snapshot (:mod:`dtdo_attitude.ros.param_snapshot`)
    declares them all again in one: every declaration counts, in order, whichever
    came first (a bag whose first controller event held one parameter read as the
    defaults before). Later changes (``changed_parameters``) are not the start's.
    """
    out = {}
    if events is None:
        return out
    for _, ev in sorted(zip(events.log_ns, events.raw), key=lambda pair: int(pair[0])):
        if ev.node == node:
            out.update({p.name: parameter_value(p.value) for p in ev.new_parameters})
    return out


@dataclass
class BagRun:
    """What one bag holds, as time series relative to the reference start."""

    path: str
    topics: dict
    t0_ns: int
    namespace: str = ''
    missing: list = field(default_factory=list)
    custom_data: dict = field(default_factory=dict)
    truncated: bool = False

    @property
    def scenario(self):
        """Scenario name recorded in the bag's custom_data, else ``bag:<file stem>``."""
        name = self.custom_data.get('scenario')
        if name:
            return name
        return 'bag:' + os.path.basename(self.path).rsplit('.', 1)[0].rsplit('_', 1)[0]

    def series(self, key):
        """Return the TopicData of a role ('error', 'estimate', ...) or None."""
        return self.topics.get(_name(self.namespace, TOPICS[key]))

    def seconds(self, ns):
        """Return times relative to the origin, in s."""
        return (np.asarray(ns, dtype=np.int64) - self.t0_ns) * 1e-9

    def controller_values(self):
        """Return the controller's initial parameters (defaults where not recorded)."""
        from ..params.nodes import controller_defaults

        values = controller_defaults()
        known = {p.name for p in CONTROLLER_PARAMETERS}
        values.update({k: v for k, v in declared_parameters(
            self.series('parameters'), _name(self.namespace, '/dtdo_controller')).items()
            if k in known})
        return values

    def plant_mode(self):
        """Return 'paper' or 'realtime' from the plant's recorded parameters."""
        events = node_parameters(self.series('parameters'),
                                 _name(self.namespace, '/quad_plant_sim'))
        for _, ch in events:
            if 'mode' in ch:
                return ch['mode']
        return 'realtime'

    def fault_time(self):
        """Return the fault onset (s from the origin) from the plant diagnostics, or None."""
        diag = self.series('diagnostics')
        if diag is None:
            return None
        for arr in diag.raw:
            for st in arr.status:
                if st.name.endswith('quad_plant_sim: plant'):
                    kv = {v.key: v.value for v in st.values}
                    stamp = kv.get('fault.onset_stamp', 'n/a')
                    if stamp not in ('n/a', 'None'):
                        return float(stamp) - self.t0_ns * 1e-9
        return None


ANALYSIS_ROLES = ('reference', 'error', 'estimate', 'torque', 'truth', 'attitude',
                  'diagnostics', 'parameters')


def load(path, namespace='', roles=ANALYSIS_ROLES, required=REQUIRED):
    """Read a bag for analysis; raise BagError if it lacks a ``required`` role."""
    wanted = {_name(namespace, TOPICS[k]): k for k in roles}
    bag = read_topics(path, set(wanted))
    topics = bag.topics
    for name, data in topics.items():
        if data.type != TYPES[wanted[name]]:
            raise BagError(f'{path}: topic {name} has type {data.type or "(no schema)"}, '
                           f'expected {TYPES[wanted[name]]}')
    run = BagRun(bag.path, topics, 0, namespace, custom_data=bag.custom_data,
                 truncated=bag.truncated)
    run.missing = [TOPICS[k] for k in roles if run.series(k) is None]
    for key in required:
        if run.series(key) is None:
            raise BagError(f'{path}: no {_name(namespace, TOPICS[key])} topic; the bag has '
                           f'{", ".join(bag.available) or "no topics"}')
    ref = run.series('reference')
    origin = ref.stamp_ns if ref is not None else run.series(required[0]).stamp_ns
    run.t0_ns = int(origin.min())
    return run


def compute_metrics(run, fault_time=None, scenario=None):
    """Return the contract :class:`~dtdo_attitude.metrics.Metrics` of a bag."""
    from ..params.scenario import build_core
    from ..analysis.stability import analyze

    values = run.controller_values()
    model, gains = build_core(values)
    mode = run.plant_mode()
    err = run.series('error')
    t = run.seconds(err.stamp_ns)
    ft = run.fault_time() if fault_time is None else float(fault_time)
    d2_true = d2_hat = est_t = None
    est, truth = run.series('estimate'), run.series('truth')
    if est is not None and truth is not None and len(truth.values) > 1:
        te = run.seconds(est.stamp_ns)
        tt = run.seconds(truth.stamp_ns)
        keep = (te >= tt[0]) & (te <= tt[-1])
        d2_hat = est.values[keep]
        d2_true = np.column_stack([np.interp(te[keep], tt, truth.values[:, j])
                                   for j in range(3)])
        est_t = te[keep]
    torque = run.series('torque')
    command = np.zeros((0, 3)) if torque is None else \
        torque.values / np.array([model.arm_length, model.arm_length, 1.0])
    att = run.series('attitude')
    diverged = bool(not np.all(np.isfinite(err.values)))
    if att is not None:
        diverged |= bool(not np.all(np.isfinite(att.values)) or
                         np.max(np.abs(att.values)) > DIVERGENCE_BOUND)
    radius = analyze(model, gains, 'euler' if mode == 'paper' else 'zoh').spectral_radius
    m = metrics_mod.compute(
        scenario=scenario or run.scenario,
        plant='euler' if mode == 'paper' else 'continuous',
        discretization=gains.discretization, observer=gains.use_observer,
        duration=float(t[-1]) if len(t) else 0.0, fault_time=ft, diverged=diverged,
        spectral_radius=radius, t=t, tracking_error=err.values, command=command,
        d2_true=d2_true, d2_hat=d2_hat, estimate_t=est_t)
    return m


def figures(run, out_dir, fault_time=None):
    """Write the bag's PNG figures; return their paths (skipping what is missing)."""
    from ..analysis import report

    os.makedirs(out_dir, exist_ok=True)
    ft = run.fault_time() if fault_time is None else fault_time
    paths = []
    att, ref = run.series('attitude'), run.series('reference')
    if att is not None and ref is not None:
        ta, tr = run.seconds(att.stamp_ns), run.seconds(ref.stamp_ns)
        ref_at = np.column_stack([np.interp(ta, tr, ref.values[:, j]) for j in range(3)])
        paths.append(report.attitude(os.path.join(out_dir, 'attitude.png'), ta, att.values,
                                     ref_at, ft, f'Attitude vs reference ({run.path})'))
    err = run.series('error')
    paths.append(report.tracking_error(os.path.join(out_dir, 'tracking_error.png'),
                                       {'recorded': (run.seconds(err.stamp_ns), err.values)}, ft))
    est, truth = run.series('estimate'), run.series('truth')
    if est is not None and truth is not None:
        te, tt = run.seconds(est.stamp_ns), run.seconds(truth.stamp_ns)
        tru = np.column_stack([np.interp(te, tt, truth.values[:, j]) for j in range(3)])
        paths.append(report.disturbance(os.path.join(out_dir, 'disturbance_estimate.png'), te,
                                        tru, est.values, ft))
    torque = run.series('torque')
    if torque is not None:
        paths.append(report.commands(os.path.join(out_dir, 'commands.png'),
                                     run.seconds(torque.stamp_ns), torque.values, ft))
        period = np.diff(torque.stamp_ns) * 1e-6  # the controller's tick period, ms
        if len(period):
            paths.append(report.histogram(os.path.join(out_dir, 'tick_period.png'), period,
                                          'controller tick period (ms)',
                                          f'Tick period: p50 {np.percentile(period, 50):.3f} ms,'
                                          f' p99 {np.percentile(period, 99):.3f} ms'))
    return paths
