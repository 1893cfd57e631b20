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


def stamp_nanoseconds(stamp):
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


LOOP_INPUT_FIELDS = ('tick_ns', 'imu_stamp_ns', 'reference_stamp_ns', 'flag', 'imu_age_ns',
                     'reference_age_ns')


def loop_inputs(*values):
    """
    Return the record of what one controller tick consumed (for exact bag replay).

    ``data`` = :data:`LOOP_INPUT_FIELDS` in nanoseconds: the tick time, the
    header stamps of the newest imu sample and reference taken, who flew the
    tick (:class:`~dtdo_attitude.live.control_loop.Flag`: 1 the law on a new
    measurement, 2 the law on the prediction, 3 recovery, 0 zero torque), and
    how old the newest accepted imu sample and reference were when the tick ran
    (their arrival, -1 before the first): what
    :meth:`~dtdo_attitude.live.control_loop.ControlLoop.record` returns.
    """
    values = list(values) + [0] * (len(LOOP_INPUT_FIELDS) - len(values))
    msg = Int64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=','.join(LOOP_INPUT_FIELDS),
                                          size=len(LOOP_INPUT_FIELDS), stride=1)]
    msg.data = [int(v) for v in values]
    return msg


def vector3_stamped(stamp, values, frame=FRAME):
    """Return a Vector3Stamped of three floats."""
    msg = Vector3Stamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame
    msg.vector.x, msg.vector.y, msg.vector.z = (float(v) for v in values)
    return msg


def vector3_values(msg):
    """Return (x, y, z) of a Vector3Stamped."""
    return (msg.vector.x, msg.vector.y, msg.vector.z)


def wrench_stamped(stamp, torque):
    """Return the torque command (force zero, frame base_link)."""
    msg = WrenchStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = FRAME
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = (float(v) for v in torque)
    return msg


def wrench_torque(msg):
    """Return the torque of a WrenchStamped."""
    t = msg.wrench.torque
    return (t.x, t.y, t.z)


TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                    history=HistoryPolicy.KEEP_LAST)  # tf2_ros's TransformBroadcaster's


def tf_message(stamp, parent, child, quaternion):
    """
    Return a tf2_msgs/TFMessage with one transform: ``parent`` -> ``child``, rotation only.

    ``quaternion`` is (x, y, z, w), the rotation from ``parent`` to ``child``
    (the Imu's orientation convention); the translation is zero.
    """
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    t = TransformStamped()
    t.header.stamp, t.header.frame_id, t.child_frame_id = stamp, parent, child
    r = t.transform.rotation
    r.x, r.y, r.z, r.w = (float(v) for v in quaternion)
    return TFMessage(transforms=[t])


def imu_message(stamp, quaternion, body_rates, angle_std=0.0, rate_std=0.0, frame=FRAME):
    """
    Return an Imu: orientation ``quaternion`` (x, y, z, w; world ENU -> body FLU), body rates.

    Covariances come from the configured noise: ``angle_std``² and
    ``rate_std``² on the diagonals (all zeros, "unknown", without noise); the
    accelerometer is not simulated (element 0 = -1, per sensor_msgs/Imu). At
    1 kHz publish :class:`ImuWriter` bytes made from one such message instead.
    """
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


def _first_double(frame_length):
    """
    Return the offset of the first double after a header whose frame_id takes ``frame_length``.

    The 4-byte encapsulation, the stamp (8), the string's length (4) and bytes, then
    padding: doubles align to 8 within the payload (after the encapsulation).
    """
    return 4 + ((16 + frame_length - 4 + 7) & ~7)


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
    pos = _first_double(length)
    if len(data) < pos + 160:
        return None
    values = struct.unpack_from(order + '4d', data, pos)
    rates = struct.unpack_from(order + '3d', data, pos + 104)   # after the 3x3 covariance
    return sec * 1_000_000_000 + nanosec, values, rates


class StampedWriter:
    """
    Serialize a stamped message by patching its template's CDR bytes: the stamp and doubles.

    ``template`` (with the frame and every constant field) is serialized once.
    ``runs`` names where the changing doubles sit, as ``(index, count)`` in units
    of doubles from the first 8-aligned double after ``header.frame_id``; for
    example ``(0, 3)`` for a Vector3Stamped's vector, ``(3, 3)`` for a
    WrenchStamped's torque, ``(0, 4), (13, 3)`` for an Imu's orientation and
    angular velocity (the 3x3 covariance between). :meth:`write` packs the new
    values and returns bytes for ``Publisher.publish``: a few µs where publishing
    a message object cost 40-60 µs, its conversion to C most of it. Tests
    deserialize the bytes and compare them with the same message built as an
    object (rclpy leaves the CDR padding bytes unset, so those may differ).
    """

    def __init__(self, template, *runs):
        from rclpy.serialization import serialize_message

        self._buf = bytearray(serialize_message(template))
        order = _CDR[bytes(self._buf[0:2])]
        base = _first_double(struct.unpack_from(order + 'I', self._buf, 12)[0])
        self._head = struct.Struct(order + 'iI')
        self._runs = [(base + 8 * index, struct.Struct(f'{order}{count}d'))
                      for index, count in runs]

    def write(self, stamp_ns, *values):
        """Return the message stamped ``stamp_ns`` (int ns), one sequence of values per run."""
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        buf = self._buf
        self._head.pack_into(buf, 4, sec, nanosec)
        for (pos, packer), v in zip(self._runs, values):
            packer.pack_into(buf, pos, *v)
        return bytes(buf)


class ImuWriter(StampedWriter):
    """A :class:`StampedWriter` for an Imu: ``write(stamp_ns, quaternion, body_rates)``."""

    def __init__(self, template):
        super().__init__(template, (0, 4), (13, 3))


class TfWriter:
    """
    Serialize :func:`tf_message` (one transform, rotation only) by patching stamp and rotation.

    The TFMessage's transform sits inside a sequence, so its offsets are found,
    not computed: a probe with marker values for the stamp and the rotation is
    serialized once and the markers are looked up in its bytes (as
    :class:`Int64Writer` does). ``write(stamp_ns, quaternion)`` then costs a few
    µs where building and publishing the message object cost about 50.
    """

    _SEC, _NSEC = 0x5EED_0001, 0x1D5E_ED02  # marker stamp (an int32 and a uint32)
    _ROT = (0.1234567890123, -0.2345678901234, 0.3456789012345, -0.4567890123456)

    def __init__(self, parent, child):
        from rclpy.serialization import serialize_message

        stamp = Imu().header.stamp
        stamp.sec, stamp.nanosec = self._SEC, self._NSEC
        self._buf = bytearray(serialize_message(tf_message(stamp, parent, child, self._ROT)))
        order = _CDR[bytes(self._buf[0:2])]
        self._head = struct.Struct(order + 'iI')
        self._rot = struct.Struct(order + '4d')
        raw = bytes(self._buf)
        self._at_stamp = raw.find(self._head.pack(self._SEC, self._NSEC))
        self._at_rot = raw.find(self._rot.pack(*self._ROT))
        if self._at_stamp < 0 or self._at_rot < 0:  # a serializer that moved the fields
            raise RuntimeError('TfWriter: the stamp or rotation markers are not in the CDR bytes')

    def write(self, stamp_ns, quaternion):
        """Return the message stamped ``stamp_ns`` (int ns) with rotation ``(x, y, z, w)``."""
        buf = self._buf
        self._head.pack_into(buf, self._at_stamp, *divmod(int(stamp_ns), 1_000_000_000))
        self._rot.pack_into(buf, self._at_rot, *quaternion)
        return bytes(buf)


class Int64Writer:
    """Serialize an Int64MultiArray of fixed layout and length by patching its data."""

    def __init__(self, template):
        from rclpy.serialization import serialize_message

        n = len(template.data)
        marks = [0x5EED_0000_0000_0000 + i for i in range(n)]
        probe = type(template)()
        probe.layout = template.layout
        probe.data = marks
        self._buf = bytearray(serialize_message(probe))
        order = _CDR[bytes(self._buf[0:2])]
        self._pos = bytes(self._buf).find(struct.pack(f'{order}{n}q', *marks))
        self._packer = struct.Struct(f'{order}{n}q')

    def write(self, values):
        """Return the message with ``values`` (ints) as its data."""
        self._packer.pack_into(self._buf, self._pos, *values)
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
