"""
Rewrite a truncated bag (recorder SIGKILLed, disk full) into a complete rosbag2 MCAP.

``ros2 bag reindex`` and the mcap CLI's ``recover`` do this for rosbag2 users;
here the records are streamed up to the first damaged one, and every schema,
channel (QoS and type hash metadata included) and message that came before
is written again, with the summary, the ``rosbag2`` metadata record and
``metadata.yaml``, so that ``rosbags`` and ``mcap``'s default readers open it.
"""

import os
from dataclasses import dataclass

from ..core.exceptions import BagError
from .mcap_io import BagWriter, RecordStream, resolve_mcap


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
    source = resolve_mcap(path)
    base = os.path.abspath(path).rstrip(os.sep)
    if base.endswith('.mcap'):
        base = os.path.splitext(base)[0]
    output = output or f'{base}_recovered'
    stream = RecordStream(source)
    writer, counts = None, {}
    for channel, rec in stream.messages():
        if writer is None:
            writer = BagWriter(output, custom_data=stream.custom_data)
        if channel.topic not in writer.topics:
            writer.add_recorded_topic(channel.topic, stream.schemas[channel.schema_id],
                                      channel.message_encoding, channel.metadata)
        writer.write(channel.topic, rec.data, rec.log_time, rec.publish_time)
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
    custom, truncated = stream.custom_data, stream.truncated
    if writer is None:
        raise BagError(f'{source}: no complete message to recover')
    writer.custom_data = {str(k): str(v) for k, v in custom.items()}
    writer.close()
    return RecoverResult(writer.directory, counts, truncated)
