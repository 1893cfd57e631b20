"""
Deterministic replay of a recorded bag through the controller's own tick (no DDS).

The controller records, per tick, what it consumed
(``dtdo_controller/loop_inputs``: tick time, the newest imu and reference
stamps taken, who flew the tick, and how old the newest accepted imu sample and
reference were). Replay hands the recorded ``imu`` and ``attitude_reference``
messages to :meth:`~dtdo_attitude.live.control_loop.ControlLoop.step` in the
same batches, with the same ages, and the recorded parameter changes at their
times, then compares every torque and flag with what the node published. The
loop decides again, on the same inputs: flying, predicting, recovering, zero
torque, restarts and gain swaps are the node's code, not a copy of it.
"""

from dataclasses import dataclass

import numpy as np

from ..bags.analyze import ANALYSIS_ROLES, _name, declared_parameters, load, node_parameters
from ..core.exceptions import BagError
from ..live.control_loop import ControlLoop, LoopOptions
from ..params.nodes import CONTROLLER_NODE_PARAMETERS, node_defaults
from ..params.scenario import DESIGNED, as_manual, build_core, with_changes
from ..params.table import CONTROLLER_PARAMETERS

NEEDED = ('imu', 'reference', 'torque', 'inputs')


@dataclass(frozen=True)
class ReplayResult:
    """
    Outcome of :func:`replay`.

    Attributes
    ----------
    max_deviation : tuple of float
        Largest |recomputed - recorded| torque per axis (N·m).
    ticks : int
        Ticks compared.
    flying_ticks : int
        Ticks on which the law ran (a new measurement or the prediction).
    flag_mismatches : int
        Ticks the replay flew differently (another Flag) from the node.

    """

    max_deviation: tuple
    ticks: int
    flying_ticks: int
    flag_mismatches: int = 0

    def within(self, tolerance):
        """Tell whether every axis deviates by at most ``tolerance`` and every flag matches."""
        return max(self.max_deviation) <= tolerance and self.flag_mismatches == 0


def _imu_rows(data):
    rows = []
    for stamp, msg in zip(data.stamp_ns, data.raw):
        o, w = msg.orientation, msg.angular_velocity
        rows.append((int(stamp), (o.x, o.y, o.z, o.w), (w.x, w.y, w.z)))
    rows.sort(key=lambda r: r[0])
    return rows


def _batch(rows, start, upto):
    """Return the rows with stamps in (start, upto] and the index after them."""
    i = start
    while i < len(rows) and rows[i][0] <= upto:
        i += 1
    return i


def replay(path, overrides=None, namespace=''):
    """
    Recompute every recorded torque through the tick; return a :class:`ReplayResult`.

    ``overrides`` (``{name: value}``) replaces controller parameters, to re-run a
    recording against a new tuning.
    """
    run = load(path, namespace, ANALYSIS_ROLES + ('imu', 'inputs'))
    missing = [_name(namespace, k) for k in NEEDED if run.series(k) is None]
    if missing:
        raise BagError(f'{path}: replay needs {", ".join(missing)}, which the bag lacks')
    inputs = run.series('inputs').values
    if inputs.shape[1] < 6:
        raise BagError(f'{path}: its loop_inputs have {inputs.shape[1]} fields, recorded by an '
                       'older controller; replay needs the 6 of this one (record it again)')
    # The declarations are the start, whenever the recorder logged them: a controller started
    # after the recorder declares each parameter in an event of its own, and taken as
    # changes they (gains: auto among them) overrode the --set values.
    node = _name(namespace, '/dtdo_controller')
    start = declared_parameters(run.series('parameters'), node)
    events = node_parameters(run.series('parameters'), node, changes_only=True)
    values = run.controller_values()
    specs = {p.name: p for p in CONTROLLER_PARAMETERS}
    if set(overrides or {}) & set(DESIGNED) and 'gains' not in (overrides or {}):
        values = as_manual(values)  # a gain set on a gains: auto bag: the design, then it
    for name, value in (overrides or {}).items():
        if name not in specs:
            raise BagError(f'--set {name}: not a controller parameter '
                           f'(known: {", ".join(specs)})')
        values[name] = specs[name].coerce(value)
    options = _options(start)
    known = set(specs) | set(options)
    changes = [(t, {k: v for k, v in ch.items() if k in known and k not in (overrides or {})})
               for t, ch in events]
    loop = ControlLoop(*build_core(values), LoopOptions.from_values(options))
    imu = _imu_rows(run.series('imu'))
    ref = run.series('reference')
    refs = sorted(zip(ref.stamp_ns.tolist(), map(tuple, ref.values.tolist())))
    torque = run.series('torque')
    recorded = dict(zip(torque.stamp_ns.tolist(), map(tuple, torque.values.tolist())))
    i_imu = i_ref = ticks = flying = mismatches = 0
    worst = np.zeros(3)
    for tick_ns, imu_ns, ref_ns, flag, imu_age, ref_age in inputs[:, :6].tolist():
        while changes and changes[0][0] <= tick_ns:  # accepted between ticks: from this one
            change = changes.pop(0)[1]
            if any(k in specs for k in change):
                values = with_changes(values, {k: v for k, v in change.items() if k in specs})
                loop.request(*build_core(values))
            if any(k in options for k in change):
                options.update({k: v for k, v in change.items() if k in options})
                loop.set_options(LoopOptions.from_values(options))
        now = tick_ns * 1e-9
        end = _batch(imu, i_imu, imu_ns)
        samples = [(*row, now - imu_age * 1e-9) for row in imu[i_imu:end]]
        i_imu, stop = end, _batch(refs, i_ref, ref_ns)
        references = [(*row, now - ref_age * 1e-9) for row in refs[i_ref:stop]]
        i_ref = stop
        res = loop.step(now, tick_ns, samples, references)
        flying += res.flag in (1, 2)
        mismatches += int(res.flag) != flag
        if tick_ns in recorded:
            worst = np.maximum(worst, np.abs(np.subtract(res.torque, recorded[tick_ns])))
            ticks += 1
    if ticks == 0:
        raise BagError(f'{path}: no torque_command matches a recorded controller tick')
    return ReplayResult(tuple(float(v) for v in worst), ticks, flying, mismatches)


def _options(start):
    """Return the controller's node options at its start (the node's defaults where missing)."""
    names = {p.name for p in CONTROLLER_NODE_PARAMETERS}
    values = {k: v for k, v in node_defaults(('controller',))['controller'].items()
              if k in names}
    values.update({k: v for k, v in start.items() if k in names})
    return values
