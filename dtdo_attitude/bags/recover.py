"""
Rewrite a truncated bag (recorder SIGKILLed, disk full) into a complete rosbag2 MCAP.

``ros2 bag reindex`` and the mcap CLI's ``recover`` do this for rosbag2 users;
here the records are streamed up to the first damaged one, and every schema,
channel (QoS and type hash metadata included) and message that came before
is written again, with the summary, the ``rosbag2`` metadata record and
``metadata.yaml``, so that ``rosbags`` and ``mcap``'s default readers open it.
"""

import os
import struct
from dataclasses import dataclass

import yaml

from ..core.exceptions import BagError
from .mcap_io import BagWriter, resolve_mcap


@dataclass(frozen=True)
class RecoverResult:
    """What :func:`recover` kept: messages per topic, and whether the input was cut short."""

    output: str
    messages: dict
    truncated: bool


def recover(path, output=None):
    """
    Write the readable part of bag ``path`` to the bag directory ``output``.

    ``output`` defaults to ``<bag>_recovered`` beside the input; it must not
    exist (or be empty). Raises BagError if nothing of the file is readable.
    """
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    source = resolve_mcap(path)
    base = os.path.abspath(path).rstrip(os.sep)
    if base.endswith('.mcap'):
        base = os.path.splitext(base)[0]
    output = output or f'{base}_recovered'
    schemas, channels, custom, truncated = {}, {}, {}, False
    writer = None
    counts = {}
    try:
        with open(source, 'rb') as fh:
            reader = StreamReader(fh, skip_magic=False, emit_chunks=False)
            try:
                for rec in reader.records:
                    if isinstance(rec, Schema):
                        schemas[rec.id] = rec
                    elif isinstance(rec, Channel):
                        channels[rec.id] = rec
                    elif isinstance(rec, Metadata) and rec.name == 'rosbag2':
                        info = yaml.safe_load(rec.metadata.get('serialized_metadata', '')) or {}
                        custom = info.get('custom_data') or {}
                    elif isinstance(rec, Message):
                        if writer is None:
                            writer = BagWriter(output, custom_data=custom)
                        channel = channels[rec.channel_id]
                        if channel.topic not in writer.topics:
                            writer.add_recorded_topic(channel.topic, schemas[channel.schema_id],
                                                      channel.message_encoding,
                                                      channel.metadata)
                        writer.write(channel.topic, rec.data, rec.log_time, rec.publish_time)
                        counts[channel.topic] = counts.get(channel.topic, 0) + 1
            except (McapError, struct.error, EOFError, ValueError):
                truncated = True
    except (McapError, struct.error, EOFError, OSError) as exc:
        raise BagError(f'{source}: not a readable MCAP bag: {exc}') from None
    if writer is None:
        raise BagError(f'{source}: no complete message to recover')
    writer.custom_data = {str(k): str(v) for k, v in custom.items()}
    writer.close()
    return RecoverResult(writer.directory, counts, truncated)
