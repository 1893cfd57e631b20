"""
``dtdo_controller/apply_tuned``: fly ``tune.file``'s gains on trial, keep them or fly back.

The helper of :class:`~.controller_node.ControllerNode` for PX4's ``MC_AT_APPLY`` 2
with a real check. The request reads the file, runs the live stability check on it
(as a parameter change would) and starts a
:class:`~dtdo_attitude.core.trial.GainTrial` in the loop; the tick judges it. A
trial that holds becomes the node's parameters (``ros2 param get`` shows them); one
that reverts leaves them as they were.
"""

from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from ..core.exceptions import DtdoError
from ..params.scenario import load_airframe, with_changes
from ..params.table import CONTROLLER_PARAMETERS

_CONTROLLER_KEYS = frozenset(p.name for p in CONTROLLER_PARAMETERS)


def _norm(v):
    return tuple(v) if isinstance(v, (list, tuple)) else v


class TrialService:
    """The service, and the node's side of a trial's end (its parameters, its log)."""

    def __init__(self, node):
        self.node = node
        self._trial, self._changes, self._base = None, {}, None
        self.committing = False  # a kept trial's values going into the parameters
        node.create_service(Trigger, 'dtdo_controller/apply_tuned', self._on_request)
        node.create_timer(0.1, self._on_timer)

    def _refuse(self, response, why):
        response.success, response.message = False, why
        self.node.get_logger().error(f'apply_tuned: refused: {why}')
        return response

    def _on_request(self, request, response):
        n = self.node
        path = n.opts['tune.file']
        if not path:
            return self._refuse(response, 'tune.file is empty: set it to the airframe file '
                                'dtdo tune wrote')
        if n.loop is None or not n.active:
            return self._refuse(response, 'the controller is not active')
        if n.loop.trial is not None and n.loop.trial.state == 'testing':
            return self._refuse(response, f'a trial of {n.loop.trial.source} is running')
        try:
            values = load_airframe(path)
        except DtdoError as exc:
            return self._refuse(response, str(exc))
        with n._lock:
            base = n._pending if n._pending is not None else n.values
        specs = n._specs
        try:
            changes = {k: specs[k].coerce(v) for k, v in values.items() if k in _CONTROLLER_KEYS}
        except DtdoError as exc:
            return self._refuse(response, f'{path}: {exc}')
        changes = {k: v for k, v in changes.items() if _norm(v) != _norm(base[k])}
        if not changes:
            return self._refuse(response, f'{path} changes nothing the controller flies')
        ok, reason, model, gains = n._check(base, changes)
        if not ok:
            return self._refuse(response, f'{path}: {reason}')
        window, bound = n.opts['tune.test_window'], n.opts['tune.revert_error']
        with n._lock:
            n._pending = with_changes(base, changes)
            self._trial = n.loop.trial_gains(model, gains, window, bound, path)
            self._changes, self._base = changes, base
        response.success = True
        response.message = (f'flying {path} on trial ({", ".join(sorted(changes))}) for '
                            f'{window:g} s; back to the previous gains if a tracking error '
                            f'passes {bound:g} rad or recovery engages')
        n.get_logger().info(f'apply_tuned: {response.message}')
        return response

    def _on_timer(self):
        trial, n = self._trial, self.node
        if trial is None or trial.state == 'testing':
            return
        self._trial = None
        if trial.state == 'reverted':
            with n._lock:  # the loop flies the previous core again: so do the values
                n.values, n._pending = self._base, None
            n.get_logger().warn(f'apply_tuned: reverted {trial.source}: {trial.reason}')
            return
        n.get_logger().info(f'apply_tuned: kept {trial.source}: {trial.reason}')
        # Checked when the trial began and flown since (the tick took them as the node's
        # values): the parameters only catch up, a designed one under gains auto included.
        self.committing = True
        try:
            n.set_parameters([Parameter(k, value=list(v) if isinstance(v, tuple) else v)
                              for k, v in self._changes.items()])
        finally:
            self.committing = False

    def status(self):
        """Return the diagnostics values of the newest trial."""
        trial = self.node.loop.trial if self.node.loop is not None else None
        if trial is None:
            return {'tune.trial': 'none'}
        return {'tune.trial': trial.state, 'tune.source': trial.source,
                'tune.reason': trial.reason or 'n/a', 'tune.worst_error': f'{trial.worst:.4f}'}


__all__ = ['TrialService']
