"""
Deterministic replay of a recorded bag through the controller core (no DDS).

The controller records, per tick, which inputs it consumed
(``dtdo_controller/loop_inputs``: tick time, stamp of the imu sample used,
stamp of the newest reference sample, who flew the tick). Replay feeds the
recorded ``imu`` and ``attitude_reference`` messages, in stamp order up to
those stamps, through the same :class:`~dtdo_attitude.runtime.ImuGate`,
:class:`~dtdo_attitude.runtime.ReferenceBuffer` and
:class:`~dtdo_attitude.controller.DtdoController` the node uses, recomputes
every torque and compares it with the recorded ``torque_command``. Ticks the
recovery mode flew (flag 3) are recomputed by the same
:class:`~dtdo_attitude.core.recovery.RecoveryController`, with the recorded
``recovery.*`` parameters (the node's defaults where none were recorded).
"""

from dataclasses import dataclass

import numpy as np

from ..bags.analyze import ANALYSIS_ROLES, _name, load, node_parameters
from ..core.controller import DtdoController
from ..core.euler import quaternion_from_euler
from ..core.recovery import RecoveryController, RecoveryGains
from ..core.exceptions import BagError
from ..params.table import CONTROLLER_PARAMETERS
from ..live.loop import ImuGate, ReferenceBuffer
from ..params.scenario import build_core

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
        Ticks on which the law ran.

    """

    max_deviation: tuple
    ticks: int
    flying_ticks: int

    def within(self, tolerance):
        """Tell whether every axis deviates by at most ``tolerance``."""
        return max(self.max_deviation) <= tolerance


def _imu_rows(data):
    rows = []
    for stamp, msg in zip(data.stamp_ns, data.raw):
        o, w = msg.orientation, msg.angular_velocity
        rows.append((int(stamp), (o.x, o.y, o.z, o.w), (w.x, w.y, w.z)))
    rows.sort(key=lambda r: r[0])
    return rows


def replay(path, overrides=None, namespace=''):
    """
    Recompute every recorded torque; return a :class:`ReplayResult`.

    ``overrides`` (``{name: value}``) replaces controller parameters, to
    re-run a recording against a new tuning.
    """
    run = load(path, namespace, ANALYSIS_ROLES + ('imu', 'inputs'))
    missing = [_name(namespace, k) for k in NEEDED if run.series(k) is None]
    if missing:
        raise BagError(f'{path}: replay needs {", ".join(missing)}, which the bag lacks')
    values = run.controller_values()
    specs = {p.name: p for p in CONTROLLER_PARAMETERS}
    for name, value in (overrides or {}).items():
        if name not in specs:
            raise BagError(f'--set {name}: not a controller parameter '
                           f'(known: {", ".join(specs)})')
        values[name] = specs[name].coerce(value)
    model, gains = build_core(values)
    changes = node_parameters(run.series('parameters'), _name(namespace, '/dtdo_controller'))[1:]
    changes = [(t, {k: v for k, v in ch.items() if k in specs and k not in (overrides or {})})
               for t, ch in changes]
    ctrl = DtdoController(model, gains)
    recovery_values = _recovery_values(run, namespace)
    rescue = RecoveryController(model, gains.command_limit, recovery_values)
    gate, refs = ImuGate(), ReferenceBuffer()
    imu = _imu_rows(run.series('imu'))
    ref = run.series('reference')
    ref_rows = sorted(zip(ref.stamp_ns.tolist(), map(tuple, ref.values.tolist())))
    torque = run.series('torque')
    recorded = dict(zip(torque.stamp_ns.tolist(), map(tuple, torque.values.tolist())))
    inputs = run.series('inputs').values
    i_imu = i_ref = 0
    worst = np.zeros(3)
    ticks = flying_ticks = 0
    in_step, out, last_flag = False, (0.0, 0.0, 0.0), 0
    for tick_ns, imu_ns, ref_ns, flying in inputs.tolist():
        while changes and changes[0][0] <= tick_ns:
            values.update(changes.pop(0)[1])
            new_model, new_gains = build_core(values)
            if new_model != ctrl.model:
                ctrl = DtdoController(new_model, new_gains)
            else:
                ctrl.set_gains(new_gains)
            rescue = RecoveryController(new_model, new_gains.command_limit, recovery_values)
        while i_imu < len(imu) and imu[i_imu][0] <= imu_ns:
            stamp, quat, rates = imu[i_imu]
            gate.accept(quat, rates, stamp)
            i_imu += 1
        while i_ref < len(ref_rows) and ref_rows[i_ref][0] <= ref_ns:
            refs.add(ref_rows[i_ref][0], ref_rows[i_ref][1])
            i_ref += 1
        # loop_inputs flag: 1 the law ran, 2 the last command held (no new imu), 3 recovery
        # flew, 0 zero torque.
        if flying in (1, 3):
            preview = refs.preview(tick_ns, ctrl.model.sample_period)
        if flying == 1:
            state = gate.state
            if not in_step:
                ctrl.reset()
                state = gate.rebase(preview.angles[0])
            u = ctrl.update(state, preview)
            out = ctrl.model.torque(u)
            flying_ticks += 1
        elif flying == 3:
            if last_flag != 3:
                rescue.reset()
            out = ctrl.model.torque(rescue.update(*gate.sample,
                                                  quaternion_from_euler(*preview.angles[0])))
        elif flying == 2:  # the last command held; the observer coasts, as in the node
            if in_step:
                ctrl.coast(ctrl.status.command)
        else:
            out = (0.0, 0.0, 0.0)
        in_step = flying == 1 or (flying == 2 and in_step)
        last_flag = flying
        if tick_ns in recorded:
            worst = np.maximum(worst, np.abs(np.subtract(out, recorded[tick_ns])))
            ticks += 1
    if ticks == 0:
        raise BagError(f'{path}: no torque_command matches a recorded controller tick')
    return ReplayResult(tuple(float(v) for v in worst), ticks, flying_ticks)


def _recovery_values(run, namespace):
    """Return the controller's recorded ``recovery.*`` gains (node defaults where missing)."""
    from ..params.nodes import node_defaults

    values = dict(node_defaults(('controller',))['controller'])
    events = node_parameters(run.series('parameters'), _name(namespace, '/dtdo_controller'))
    if events:
        values.update({k: v for k, v in events[0][1].items() if k.startswith('recovery.')})
    return RecoveryGains.from_values(values)
