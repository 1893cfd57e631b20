"""Message conversions and QoS profiles of the interface contract (DESIGN.md §3)."""

import struct

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu
from std_msgs.msg import Int64MultiArray, MultiArrayDimension

from ..core.euler import euler_rates_to_body, quaternion_from_euler

SENSOR_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                        history=HistoryPolicy.KEEP_LAST)
RELIABLE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST)
FRAME = 'base_link'


def stamp_seconds(stamp):
    """Return a builtin_interfaces/Time as float seconds."""
    return stamp.sec + 1e-9 * stamp.nanosec


def stamp_nanoseconds(stamp):
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


LOOP_INPUT_FIELDS = ('tick_ns', 'imu_stamp_ns', 'reference_stamp_ns', 'flying')


def loop_inputs(tick_ns, imu_ns, reference_ns, flying, msg=None):
    """
    Return the record of what one controller tick consumed (for exact bag replay).

    ``data`` = (tick time, header stamp of the imu sample used, header stamp of
    the newest reference sample used, and a flag: 1 the law ran, 2 the last command was
    held for want of a new imu sample, 0 zero torque), nanoseconds.
    """
    if msg is None:
        msg = Int64MultiArray()
        msg.layout.dim = [MultiArrayDimension(label=','.join(LOOP_INPUT_FIELDS),
                                              size=len(LOOP_INPUT_FIELDS), stride=1)]
    msg.data = [int(tick_ns), int(imu_ns), int(reference_ns), int(flying)]
    return msg


def vector3_stamped(stamp, values, frame=FRAME, msg=None):
    """Return a Vector3Stamped of three floats (filling ``msg`` if given, to save allocations)."""
    msg = Vector3Stamped() if msg is None else msg
    msg.header.stamp = stamp
    msg.header.frame_id = frame
    msg.vector.x, msg.vector.y, msg.vector.z = (float(v) for v in values)
    return msg


def vector3_values(msg):
    """Return (x, y, z) of a Vector3Stamped."""
    return (msg.vector.x, msg.vector.y, msg.vector.z)


def wrench_stamped(stamp, torque, msg=None):
    """Return the torque command (force zero, frame base_link); fills ``msg`` if given."""
    msg = WrenchStamped() if msg is None else msg
    msg.header.stamp = stamp
    msg.header.frame_id = FRAME
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = (float(v) for v in torque)
    return msg


def wrench_torque(msg):
    """Return the torque of a WrenchStamped."""
    t = msg.wrench.torque
    return (t.x, t.y, t.z)


def imu_message(stamp, quaternion, body_rates, angle_std=0.0, rate_std=0.0, frame=FRAME,
                msg=None):
    """
    Return an Imu: orientation ``quaternion`` (x, y, z, w; world ENU -> body FLU), body rates.

    Covariances come from the configured noise: ``angle_std``² and
    ``rate_std``² on the diagonals (all zeros, "unknown", without noise); the
    accelerometer is not simulated (element 0 = -1, per sensor_msgs/Imu).
    ``msg``, an Imu this function built before with the same noise and frame,
    is refilled (stamp, orientation, rates) instead of building a new one: at
    1 kHz the allocation is most of the cost.
    """
    if msg is not None:
        msg.header.stamp = stamp
        o, w = msg.orientation, msg.angular_velocity
        o.x, o.y, o.z, o.w = (float(v) for v in quaternion)
        w.x, w.y, w.z = (float(v) for v in body_rates)
        return msg
    msg = Imu()
    msg.header.stamp = stamp
    msg.header.frame_id = frame
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = \
        (float(v) for v in quaternion)
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = \
        (float(v) for v in body_rates)
    for cov, std in ((msg.orientation_covariance, angle_std),
                     (msg.angular_velocity_covariance, rate_std)):
        if std > 0.0:
            cov[0] = cov[4] = cov[8] = float(std) ** 2
    msg.linear_acceleration_covariance[0] = -1.0  # no accelerometer data
    return msg


def euler_imu_message(stamp, attitude, euler_rates, **kwargs):
    """Return the Imu of a state given as ZYX Euler angles and their rates (the paper's)."""
    return imu_message(stamp, quaternion_from_euler(*attitude),
                       euler_rates_to_body(attitude, euler_rates), **kwargs)


_CDR = {b'\x00\x01': '<', b'\x00\x00': '>'}  # plain CDR, little / big endian


def imu_from_cdr(data):
    """
    Return ``(stamp_ns, (x, y, z, w), (p, q, r))`` read straight from a serialized Imu.

    The controller's tick needs three fields of a 332-byte message; reading
    them at their CDR offsets (header stamp, then ``frame_id``, then the
    8-aligned orientation and angular velocity) costs a few µs where
    ``deserialize_message`` builds the whole message with its three 3x3
    covariance arrays (about 30 µs alone, 200 µs in a busy process). Returns
    None for an encapsulation other than plain CDR (the caller then
    deserializes) or a buffer too short. A test checks it against
    ``deserialize_message`` on random messages.
    """
    order = _CDR.get(bytes(data[0:2]))
    if order is None or len(data) < 16:
        return None
    sec, nanosec, length = struct.unpack_from(order + 'iII', data, 4)
    pos = 16 + length
    pos = 4 + ((pos - 4 + 7) & ~7)                  # doubles align to 8 in the payload
    if len(data) < pos + 160:
        return None
    values = struct.unpack_from(order + '4d', data, pos)
    rates = struct.unpack_from(order + '3d', data, pos + 104)   # after the 3x3 covariance
    return sec * 1_000_000_000 + nanosec, values, rates


class ImuWriter:
    """
    Serialize Imu messages by patching a template's CDR bytes: stamp, orientation, rates.

    ``template`` (an Imu with the frame and covariances to publish) is serialized
    once; :meth:`write` packs the three changing fields at their offsets (the
    layout :func:`imu_from_cdr` reads) and returns bytes for
    ``Publisher.publish``. At 1 kHz this costs a few µs where publishing the
    message object cost about 60 µs, its conversion to C most of it (the
    three 3x3 covariance arrays). A test checks the bytes against
    ``serialize_message`` of the same message.
    """

    def __init__(self, template):
        from rclpy.serialization import serialize_message

        self._buf = bytearray(serialize_message(template))
        self._order = _CDR[bytes(self._buf[0:2])]
        length = struct.unpack_from(self._order + 'I', self._buf, 12)[0]
        self._pos = 4 + ((16 + length - 4 + 7) & ~7)   # as imu_from_cdr
        self._head = struct.Struct(self._order + 'iI')
        self._quat = struct.Struct(self._order + '4d')
        self._rates = struct.Struct(self._order + '3d')

    def write(self, stamp_ns, quaternion, rates):
        """Return the serialized Imu stamped ``stamp_ns`` (int ns) with these values."""
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        self._head.pack_into(self._buf, 4, sec, nanosec)
        self._quat.pack_into(self._buf, self._pos, *quaternion)
        self._rates.pack_into(self._buf, self._pos + 104, *rates)
        return bytes(self._buf)


def imu_fields(msg):
    """Return ((x, y, z, w), (p, q, r)) of an Imu."""
    o, w = msg.orientation, msg.angular_velocity
    return (o.x, o.y, o.z, o.w), (w.x, w.y, w.z)


LEVELS = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
          'ERROR': DiagnosticStatus.ERROR}


def diagnostics(stamp, name, level, message, values):
    """Return a DiagnosticArray with one status; ``values`` a mapping of key -> value."""
    status = DiagnosticStatus(level=LEVELS[level], name=name, message=message,
                              hardware_id='dtdo_attitude')
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    arr.status = [status]
    return arr
