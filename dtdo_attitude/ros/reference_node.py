"""Node ``attitude_reference``: the paper's erf profile (default), step, sine or hold."""

from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

from . import messages as m
from .spinning import loop_clock, run
from .params import changes_of, declare
from ..core.exceptions import DtdoError
from ..params.nodes import REFERENCE_PARAMETERS
from ..sim.references import make_reference


def _build(values):
    return make_reference(values['reference.type'], values['reference.amplitude'],
                          values['reference.rate'], values['reference.frequency'],
                          values['reference.start'], values['reference.frequencies'])


class ReferenceNode(Node):
    """Publish ``attitude_reference`` with t counted from the node's start."""

    def __init__(self, **kwargs):
        super().__init__('attitude_reference', **kwargs)
        self.values = declare(self, REFERENCE_PARAMETERS, read_only=('publish_rate',))
        self.reference = _build(self.values)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._steady = loop_clock(self)  # steady, or the ROS clock with use_sim_time
        self.start_ns = None  # ROS time of t = 0, the first tick (on sim time, the first /clock)
        self.pub = self.create_publisher(Vector3Stamped, 'attitude_reference', m.RELIABLE_QOS)
        self.create_timer(1.0 / self.values['publish_rate'], self._on_timer, clock=self._steady)

    def _on_timer(self):
        # One clock reading gives both the stamp and the time the profile is sampled at: the
        # controller fits its preview through the stamps, so a value sampled at another instant
        # than its stamp says (the steady clock read, then a preemption, then the stamp) is a
        # kink in the reference. A 6 ms one kicked the paper's near-deadbeat loop to 10 rad/s.
        stamp = self.get_clock().now()
        now = stamp.nanoseconds
        if self.start_ns is None:
            if now == 0:  # use_sim_time and no /clock yet
                return
            self.start_ns = now
        angles, _ = self.reference.sample((now - self.start_ns) * 1e-9)
        self.pub.publish(m.vector3_stamped(stamp.to_msg(), angles))

    def _on_set_parameters(self, params):
        changes = changes_of(params, REFERENCE_PARAMETERS)
        try:
            reference = _build({**self.values, **changes})
        except DtdoError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.values.update(changes)
        self.reference = reference
        return SetParametersResult(successful=True)


def main(args=None):
    """Run ``attitude_reference`` until shut down."""
    run(ReferenceNode, args, name='reference')


if __name__ == '__main__':
    main()
