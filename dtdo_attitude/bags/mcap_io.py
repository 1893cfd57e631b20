"""
Rosbag2-compatible MCAP bags: writing (as rosbag2 Jazzy does) and fast reading.

Writing: :class:`BagWriter` makes ``<dir>/metadata.yaml`` and ``<dir>/<name>_0.mcap``
with the ``ros2`` profile, ``ros2msg`` schemas holding the full message
definition (top-level ``.msg`` then each dependency after a line of 80 ``=``
and ``MSG: pkg/Type``), ``cdr`` channels with ``offered_qos_profiles`` and
``topic_type_hash`` metadata, and the ``rosbag2`` metadata record. Chunks are
closed at ``chunk_size`` bytes and on :meth:`BagWriter.flush`, so a process
killed with SIGKILL leaves every completed chunk readable.

Reading: :func:`read_topics` returns numpy arrays per topic; stamped vector
types are decoded straight from CDR, anything else through ``mcap_ros2``.
No rclpy is needed.
"""

import json
import os
import re
import struct
from dataclasses import dataclass, field

import numpy as np
import yaml

from ..core.exceptions import BagError

_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
               'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
DELIMITER = '=' * 80
_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)


def _share_dirs():
    dirs = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    import sys
    dirs.append(sys.prefix)
    return [os.path.join(d, 'share') for d in dirs]


def _msg_file(type_name, ext='msg'):
    pkg, _, name = type_name.split('/')
    for share in _share_dirs():
        path = os.path.join(share, pkg, 'msg', f'{name}.{ext}')
        if os.path.isfile(path):
            return path
    raise BagError(f'{type_name}: no {ext} file under AMENT_PREFIX_PATH or {_share_dirs()[-1]}')


def _normalize(type_name):
    """Return ``pkg/msg/Type`` for ``pkg/Type`` or ``pkg/msg/Type``."""
    parts = type_name.split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    if len(parts) == 3 and parts[1] == 'msg':
        return type_name
    raise BagError(f'message type: expected pkg/msg/Type, got {type_name!r}')


def _dependencies(type_name, text):
    """Return the non-primitive field types of a ``.msg`` text, in order, normalized."""
    pkg = type_name.split('/')[0]
    deps = []
    for line in text.splitlines():
        tokens = line.split('#', 1)[0].split()
        if len(tokens) < 2:
            continue
        kind = re.sub(r'\[.*\]$', '', tokens[0]).split('<=')[0]
        if kind in _PRIMITIVES:
            continue  # primitives and constants
        full = _normalize(kind if '/' in kind else f'{pkg}/{kind}')
        if full not in deps:
            deps.append(full)
    return deps


def message_definition(type_name):
    """Return the ``ros2msg`` full definition of ``pkg/msg/Type`` as rosbag2 writes it."""
    type_name = _normalize(type_name)
    seen, order = {type_name}, []

    def visit(name):
        with open(_msg_file(name), encoding='utf-8') as fh:
            text = fh.read()
        for dep in _dependencies(name, text):
            if dep not in seen:
                seen.add(dep)
                order.append(dep)
                visit(dep)
        return text

    top = visit(type_name)
    parts = [top.rstrip('\n')]
    for dep in order:
        with open(_msg_file(dep), encoding='utf-8') as fh:
            pkg, _, name = dep.split('/')
            parts.append(f'{DELIMITER}\nMSG: {pkg}/{name}\n{fh.read().rstrip()}')
    return '\n'.join(parts) + '\n'


def type_hash(type_name):
    """Return the RIHS01 type description hash rosidl generated for the type."""
    type_name = _normalize(type_name)
    with open(_msg_file(type_name, 'json'), encoding='utf-8') as fh:
        hashes = json.load(fh)['type_hashes']
    return next(h['hash_string'] for h in hashes if h['type_name'] == type_name)


@dataclass(frozen=True)
class QosSpec:
    """The QoS a publisher offers, as rosbag2 v9 metadata writes it."""

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'

    def to_yaml(self):
        """Return the ``offered_qos_profiles`` YAML string (a list of one profile)."""
        inf = {'sec': 9223372036, 'nsec': 854775807}
        return yaml.safe_dump([{
            'history': self.history, 'depth': self.depth, 'reliability': self.reliability,
            'durability': self.durability, 'deadline': inf, 'lifespan': inf,
            'liveliness': 'automatic', 'liveliness_lease_duration': inf,
            'avoid_ros_namespace_conventions': False}], sort_keys=False).strip()


def starts_with_header(definition):
    """Tell whether a ``.msg`` definition's first field is a ``std_msgs/Header``."""
    for line in definition.splitlines():
        line = line.split('#', 1)[0].strip()
        if line:
            return line.split()[0] in ('std_msgs/Header', 'Header', 'std_msgs/msg/Header')
    return False


def header_stamp_ns(data):
    """Return the header stamp (ns) at the start of a CDR message, or None."""
    if len(data) < 12 or data[1] not in (0, 1):
        return None
    sec, nsec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
    return sec * 1_000_000_000 + nsec


@dataclass
class _Topic:
    channel: int
    type: str
    qos: QosSpec
    hash: str
    qos_list: list = None
    received: int = 0
    written: int = 0
    stamped: bool = False  # the type starts with a Header: publish_time is its stamp


class BagWriter:
    """
    Write a rosbag2 (Jazzy) MCAP bag directory.

    Parameters
    ----------
    directory : str
        Bag directory to create (must not exist or be empty).
    chunk_size : int
        Bytes of messages per chunk before it is closed and written.
    compression : str
        ``zstd``, ``lz4`` or ``none``.

    """

    def __init__(self, directory, chunk_size=256 * 1024, compression='zstd', custom_data=None):
        from mcap.writer import CompressionType, Writer

        self.directory = os.path.abspath(directory)
        if os.path.isdir(self.directory) and os.listdir(self.directory):
            raise BagError(f'bag directory {self.directory} exists and is not empty')
        os.makedirs(self.directory, exist_ok=True)
        self.name = os.path.basename(self.directory.rstrip(os.sep))
        self.file_name = f'{self.name}_0.mcap'
        self.path = os.path.join(self.directory, self.file_name)
        self._fh = open(self.path, 'wb')
        comp = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE}
        if compression not in comp:
            raise BagError(f'compression: expected zstd, lz4 or none, got {compression!r}')
        self._writer = Writer(self._fh, chunk_size=chunk_size, compression=comp[compression])
        self._writer.start(profile='ros2', library='dtdo_attitude mcap recorder')
        self.topics, self._schemas = {}, {}
        self.first_ns, self.last_ns = None, None
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.closed = False

    def add_topic(self, topic, type_name, qos=QosSpec()):
        """Register a topic (``/name``, ``pkg/msg/Type``) before writing to it."""
        type_name = _normalize(type_name)
        definition = message_definition(type_name)
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                type_name, 'ros2msg', definition.encode())
        digest = type_hash(type_name)
        channel = self._writer.register_channel(
            topic, 'cdr', self._schemas[type_name],
            {'offered_qos_profiles': qos.to_yaml(), 'topic_type_hash': digest})
        self.topics[topic] = _Topic(channel, type_name, qos, digest, yaml.safe_load(qos.to_yaml()),
                                    stamped=starts_with_header(definition))

    def add_recorded_topic(self, topic, schema, message_encoding, metadata):
        """Register a topic exactly as another bag recorded it (``schema`` an mcap Schema)."""
        if schema.name not in self._schemas:
            self._schemas[schema.name] = self._writer.register_schema(
                schema.name, schema.encoding, schema.data)
        channel = self._writer.register_channel(topic, message_encoding,
                                                self._schemas[schema.name], dict(metadata))
        qos_text = metadata.get('offered_qos_profiles', '')
        self.topics[topic] = _Topic(channel, schema.name, QosSpec(),
                                    metadata.get('topic_type_hash', ''),
                                    yaml.safe_load(qos_text) if qos_text else [],
                                    stamped=starts_with_header(schema.data.decode(
                                        'utf-8', 'replace')))

    def write(self, topic, data, log_time_ns, publish_time_ns=None):
        """
        Write one CDR payload.

        ``publish_time_ns`` defaults to the header stamp of a type that starts with a
        ``std_msgs/Header``, else (PX4's messages, a String) to ``log_time_ns``.
        """
        t = self.topics[topic]
        t.received += 1
        stamp = publish_time_ns
        if stamp is None and t.stamped:
            stamp = header_stamp_ns(data)
        if stamp is None or not 0 <= stamp < 1 << 63:  # a stamp before 1970: the log time
            stamp = log_time_ns
        self._writer.add_message(t.channel, log_time=int(log_time_ns), data=bytes(data),
                                 publish_time=int(stamp), sequence=t.written)
        t.written += 1
        self.first_ns = log_time_ns if self.first_ns is None else min(self.first_ns, log_time_ns)
        self.last_ns = log_time_ns if self.last_ns is None else max(self.last_ns, log_time_ns)

    def flush(self):
        """Close the open chunk and push it to the file; refresh metadata.yaml."""
        self._writer.flush()
        self._fh.flush()
        self._write_metadata_yaml()

    def counts(self):
        """Return ``{topic: (received, written)}``."""
        return {k: (v.received, v.written) for k, v in self.topics.items()}

    def _metadata(self):
        start = self.first_ns or 0
        duration = (self.last_ns - self.first_ns) if self.first_ns is not None else 0
        total = sum(t.written for t in self.topics.values())
        return {
            'version': 9, 'storage_identifier': 'mcap', 'relative_file_paths': [self.file_name],
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start}, 'message_count': total,
            'topics_with_message_count': [
                {'topic_metadata': {'name': name, 'type': t.type, 'serialization_format': 'cdr',
                                    'offered_qos_profiles': t.qos_list,
                                    'type_description_hash': t.hash},
                 'message_count': t.written} for name, t in self.topics.items()],
            'compression_format': '', 'compression_mode': '',
            'files': [{'path': self.file_name, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': total}],
            'custom_data': self.custom_data or None, 'ros_distro': 'jazzy'}

    def _write_metadata_yaml(self):
        text = yaml.dump({'rosbag2_bagfile_information': self._metadata()}, sort_keys=False,
                         Dumper=_DUMPER)
        tmp = os.path.join(self.directory, '.metadata.yaml.tmp')
        with open(tmp, 'w', encoding='utf-8') as fh:
            fh.write(text)
        os.replace(tmp, os.path.join(self.directory, 'metadata.yaml'))

    def close(self):
        """Finish the file (summary, rosbag2 metadata record) and write metadata.yaml."""
        if self.closed:
            return self.counts()
        self.closed = True
        meta = yaml.safe_dump(self._metadata(), sort_keys=False)
        self._writer.add_metadata('rosbag2', {'serialized_metadata': meta})
        self._writer.finish()
        self._fh.close()
        self._write_metadata_yaml()
        return self.counts()


# Reading ----------------------------------------------------------------------------------

@dataclass
class TopicData:
    """
    Decoded series of one topic.

    ``log_ns``/``stamp_ns`` are int64 arrays; ``values`` an (n, k) float array
    (vector and torque topics), ``raw`` the decoded messages (other types).
    """

    type: str
    log_ns: np.ndarray
    stamp_ns: np.ndarray
    values: np.ndarray = None
    raw: list = field(default_factory=list)


def resolve_mcap(path):
    """Return the ``.mcap`` file of a bag directory or file, or raise BagError."""
    if os.path.isdir(path):
        files = sorted(f for f in os.listdir(path) if f.endswith('.mcap'))
        if not files:
            raise BagError(f'{path}: no .mcap file in this bag directory')
        return os.path.join(path, files[0])
    if not os.path.isfile(path):
        raise BagError(f'{path}: no such bag file or directory')
    with open(path, 'rb') as fh:
        magic = fh.read(8)
    if magic != b'\x89MCAP0\r\n':
        raise BagError(f'{path}: not an MCAP file (bad magic bytes)')
    return path


def _vector_from_cdr(data):
    """Decode Vector3Stamped / WrenchStamped torque (x, y, z) from CDR, little endian."""
    n = struct.unpack_from('<I', data, 12)[0]        # frame_id length incl. NUL
    off = 16 + n
    off += (-(off - 4)) % 8                          # align doubles (CDR origin after header)
    return off


_FAST = {'geometry_msgs/msg/Vector3Stamped': 0, 'geometry_msgs/msg/WrenchStamped': 24}


@dataclass
class Bag:
    """A bag read by :func:`read_topics`: series per topic and rosbag2 custom_data."""

    topics: dict
    custom_data: dict
    path: str
    available: tuple = ()
    truncated: bool = False


class RecordStream:
    """
    The messages of an MCAP file, streamed up to its first damaged record.

    After (or during) :meth:`messages`, ``schemas`` and ``channels`` hold what
    came before, ``custom_data`` the rosbag2 metadata record's, and
    ``truncated`` tells whether the file ended early (recorder killed, disk full).
    """

    def __init__(self, mcap_path):
        self.path = mcap_path
        self.schemas, self.channels, self.custom_data, self.truncated = {}, {}, {}, False

    def messages(self):
        """Yield ``(channel, message)`` records; raise BagError if nothing is readable."""
        from mcap.exceptions import McapError
        from mcap.records import Channel, Message, Metadata, Schema
        from mcap.stream_reader import StreamReader

        try:
            with open(self.path, 'rb') as fh:
                reader = StreamReader(fh, skip_magic=False, emit_chunks=False)
                try:
                    for rec in reader.records:
                        if isinstance(rec, Schema):
                            self.schemas[rec.id] = rec
                        elif isinstance(rec, Channel):
                            self.channels[rec.id] = rec
                        elif isinstance(rec, Metadata) and rec.name == 'rosbag2':
                            info = yaml.safe_load(rec.metadata.get('serialized_metadata', ''))
                            self.custom_data = (info or {}).get('custom_data') or {}
                        elif isinstance(rec, Message):
                            yield self.channels[rec.channel_id], rec
                except (McapError, struct.error, EOFError, ValueError) as exc:
                    if not self.channels:
                        raise BagError(f'{self.path}: not a readable MCAP bag: {exc}') from None
                    self.truncated = True  # keep every complete chunk
        except (McapError, struct.error, EOFError, OSError) as exc:
            raise BagError(f'{self.path}: not a readable MCAP bag: {exc}') from None


def read_topics(path, topics=None):
    """
    Read a bag into a :class:`Bag` of ``{topic: TopicData}``, robust to a truncated tail.

    Raises
    ------
    BagError
        If the file is not a readable MCAP bag.

    """
    mcap_path = resolve_mcap(path)
    stream = RecordStream(mcap_path)
    rows = {}
    for ch, rec in stream.messages():
        if topics is None or ch.topic in topics:
            rows.setdefault(ch.topic, []).append(rec)
    schemas, channels = stream.schemas, stream.channels
    custom, truncated = stream.custom_data, stream.truncated
    out = {}
    for topic, recs in rows.items():
        ch = channels[recs[0].channel_id]
        schema = schemas.get(ch.schema_id)
        type_name = schema.name if schema is not None else ''
        try:
            out[topic] = _decode(type_name, recs, schema)
        except BagError:
            raise
        except Exception as exc:  # noqa: B902 - any decoder failure is a bad bag
            raise BagError(f'{mcap_path}: cannot decode {topic} ({type_name or "no schema"}): '
                           f'{exc}') from None
    if not custom and os.path.isdir(path):
        try:
            with open(os.path.join(path, 'metadata.yaml'), encoding='utf-8') as fh:
                info = yaml.safe_load(fh)['rosbag2_bagfile_information']
            custom = info.get('custom_data') or {}
        except (OSError, KeyError, TypeError, yaml.YAMLError):
            custom = {}
    return Bag(out, custom, mcap_path, tuple(sorted({c.topic for c in channels.values()})),
               truncated)


def _decode(type_name, recs, schema):
    log = np.fromiter((r.log_time for r in recs), dtype=np.int64, count=len(recs))
    stamp = np.fromiter((r.publish_time for r in recs), dtype=np.int64, count=len(recs))
    if schema is None or schema.encoding != 'ros2msg':
        raise BagError(f'{type_name or "topic without schema"}: unknown type (no ros2msg '
                       f'schema to decode it)')
    if type_name in ('geometry_msgs/msg/Vector3Stamped', 'geometry_msgs/msg/WrenchStamped'):
        extra = _FAST[type_name]
        vals = np.empty((len(recs), 3))
        for i, r in enumerate(recs):
            off = _vector_from_cdr(r.data) + extra
            vals[i] = struct.unpack_from('<3d', r.data, off)
        return TopicData(type_name, log, stamp, vals)
    if type_name == 'std_msgs/msg/Int64MultiArray':
        from mcap_ros2.decoder import DecoderFactory
        dec = DecoderFactory().decoder_for('cdr', schema)
        vals = np.array([list(dec(r.data).data) for r in recs], dtype=np.int64)
        return TopicData(type_name, log, stamp, vals)
    from mcap_ros2.decoder import DecoderFactory
    dec = DecoderFactory().decoder_for('cdr', schema)
    if dec is None:
        raise BagError(f'{type_name}: no decoder for this schema')
    return TopicData(type_name, log, stamp, None, [dec(r.data) for r in recs])
