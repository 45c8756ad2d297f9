"""rosbag2 bags (MCAP storage) of FDA runs: writing raw CDR messages and reading them back.

The project's message definitions are registered in a Jazzy typestore from the installed .msg
files, so the bag embeds full schemas and opens in any MCAP tool (Foxglove, mcap_ros2).
"""
from __future__ import annotations

import functools
import os
import pathlib
import struct
from typing import Iterable, Mapping
import importlib
import warnings

from fda_ros.topics import FINAL_STEP_OFFSET
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from ament_index_python.packages import get_package_share_directory
from mcap.reader import NonSeekingReader
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message, serialize_message

MSG_PACKAGE = 'fda_msgs'


def msg_dir() -> pathlib.Path:
    """Folder of the installed fda_msgs .msg files."""
    return pathlib.Path(get_package_share_directory(MSG_PACKAGE)) / 'msg'


def fda_typestore(directory: pathlib.Path | None = None):
    """A Jazzy typestore that also knows every fda_msgs type (the installed ones: built once)."""
    if directory is None:
        return _installed_typestore()
    return _typestore_of(directory)


@functools.lru_cache(maxsize=1)
def _installed_typestore():
    return _typestore_of(msg_dir())


def _typestore_of(directory: pathlib.Path):
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(directory.glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(), f'{MSG_PACKAGE}/msg/{path.stem}'))
    store.register(types)
    return store


def step_of(raw: bytes | memoryview) -> int:
    """The ``step`` field of an fda message in CDR: it follows ``std_msgs/Header header``."""
    little = raw[1] == 1  # encapsulation CDR_LE = 00 01
    order = '<' if little else '>'
    (length,) = struct.unpack_from(order + 'I', raw, 4 + 8)  # frame_id length after the stamp
    offset = 8 + 4 + length          # relative to the CDR body (after the 4-byte encapsulation)
    offset += -offset % 8            # uint64 alignment
    (step,) = struct.unpack_from(order + 'Q', raw, 4 + offset)
    return step


class RunCompletion:
    """Knows when every recorded topic has delivered its last step of an N-step run."""

    def __init__(self, steps: int, topics: Iterable[str]) -> None:
        self.steps = steps
        self.expected = {t: steps + FINAL_STEP_OFFSET.get(t, 0) for t in topics}
        self.last = {t: -1 for t in self.expected}
        self.counts = {t: 0 for t in self.expected}

    def observe(self, topic: str, step: int) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1
        # a step past the run's last is no step of it (a bridge sampling on, a broken or
        # foreign publisher): it must not end the recording early
        if self.last.get(topic, -1) < step <= self.expected.get(topic, step):
            self.last[topic] = step

    @property
    def done(self) -> bool:
        return all(self.last[t] >= n for t, n in self.expected.items())

    @property
    def steps_done(self) -> int:
        """Steps of the run that every topic has delivered (0 .. N): the slowest topic's last
        step, counted against its final one."""
        if not self.expected:
            return 0
        return max(0, min(self.steps - (n - self.last[t]) for t, n in self.expected.items()))

    def missing(self) -> dict:
        return {t: (self.last[t], n) for t, n in self.expected.items() if self.last[t] < n}


def write_progress(path, completion: RunCompletion) -> None:
    """``"done total"`` of ``completion`` at ``path``, whole or not at all (renamed over)."""
    path = pathlib.Path(path)
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(f'{completion.steps_done} {completion.steps}\n')
    os.replace(tmp, path)


def read_progress(path) -> int | None:
    """The steps done that :func:`write_progress` last wrote at ``path``; None before."""
    try:
        return int(pathlib.Path(path).read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


class BagRecorder:
    """Write raw CDR messages of fixed topics into ``path`` (rosbag2 v9 layout, MCAP storage).

    :meth:`close` finalizes the bag (metadata.yaml, MCAP summary); call it on every exit path.
    """

    def __init__(self, path: str | pathlib.Path, topics: Mapping[str, str], *,
                 typestore=None, chunk_messages: int = 500) -> None:
        self.path = pathlib.Path(path)
        store = typestore or fda_typestore()
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections = {topic: self._writer.add_connection(topic, msgtype, typestore=store)
                             for topic, msgtype in topics.items()}
        self.closed = False
        self.count = 0
        self.committed = 0      # messages in complete chunks pushed to the file (count)
        self.chunk_messages = chunk_messages

    def write(self, topic: str, timestamp_ns: int, raw: bytes | memoryview) -> None:
        self._writer.write(self._connections[topic], timestamp_ns, raw)
        self.count += 1
        if self.count % self.chunk_messages == 0:
            self.flush()

    def flush(self) -> bool:
        """Close the pending MCAP chunk and push it to the file; True if there was one.
        rosbags buffers up to 1 MiB per chunk in memory; a recorder killed with SIGKILL loses
        only the open chunk, and a truncated bag is read up to its last complete chunk
        (:func:`read_raw`). Afterwards :attr:`committed` messages are safe on disk."""
        storage = getattr(self._writer, 'storage', None)
        chunk = getattr(storage, 'chunk', None)
        if chunk is None or not chunk.bio.tell():
            return False
        storage.close_chunk()
        storage.bio.flush()
        self.committed = self.count
        return True

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._writer.close()


class BagSchemaWarning(UserWarning):
    """A bag was written with other definitions of its message types than the installed ones
    (an older fda_msgs) with other fields: its messages were read through the definitions it
    embeds."""


def read_bag(path: str | pathlib.Path) -> dict:
    """All messages of a bag, decoded: {topic: [(timestamp_ns, msg), ...]} in log order.

    Decoding uses rclpy's own deserializer with the generated message classes, the same CDR
    implementation that wrote the data: rosbags 0.11.9 misreads a message whose empty float64[]
    is followed by a narrower field ("CDR message size mismatch"; Fast CDR aligns the empty
    sequence to 8, rosbags does not), while mcap_ros2 and rclpy agree.

    A topic whose embedded definition differs from the installed one (a bag of an older
    fda_msgs) is decoded with that definition by mcap_ros2 and copied into the installed
    class: fields the bag's type lacks keep their defaults, fields the installed type lacks
    are dropped, and a :class:`BagSchemaWarning` says which.
    """
    out: dict = {}
    with Reader(pathlib.Path(path)) as reader:
        decoders = {}
        for conn in reader.connections:
            out.setdefault(conn.topic, [])
            cls = message_class(conn.msgtype)
            embedded = conn.msgdef.data if conn.msgdef is not None else ''
            decoders[conn.id] = (_upgrader(conn.topic, conn.msgtype, embedded)
                                 or (lambda raw, c=cls: deserialize_message(raw, c)))
        for conn, timestamp, raw in reader.messages():
            out[conn.topic].append((timestamp, decoders[conn.id](raw)))
    return out


def _upgrader(topic: str, msgtype: str, embedded: str):
    """None if the bag's definition ``embedded`` of ``msgtype`` is the installed one (or
    unknown), else a function from the bag's raw CDR to an instance of the installed class:
    decoded by mcap_ros2 with the bag's own definition, then copied (see :func:`read_bag`)."""
    if not embedded:
        return None
    try:
        installed = fda_typestore().generate_msgdef(msgtype, ros_version=2)[0]
    except Exception:  # noqa: BLE001 - a type rosbags does not know: trust the installed class
        return None
    if installed == embedded:
        return None

    cls = message_class(msgtype)
    schema = Schema(id=1, name=msgtype, encoding='ros2msg', data=embedded.encode())
    decode = DecoderFactory().decoder_for('cdr', schema)
    old_fields = _embedded_fields(embedded)
    new_fields = list(cls.get_fields_and_field_types())
    added = [f for f in new_fields if f not in old_fields]
    dropped = [f for f in old_fields if f not in new_fields]
    if added or dropped:      # else only the text differs (comments, another recorder)
        warnings.warn(BagSchemaWarning(
            f'{topic}: the bag\'s {msgtype} is another definition than the installed one, '
            f'read through its own'
            + (f'; {", ".join(added)} at their defaults' if added else '')
            + (f'; {", ".join(dropped)} dropped' if dropped else '')), stacklevel=3)
    return lambda raw: _copy_into(decode(bytes(raw)), cls)


def _embedded_fields(text: str) -> list:
    """Field names of the top-level message of an embedded (concatenated) definition."""
    names = []
    for line in text.split('\n'):
        if line.startswith('=' * 10):        # the first nested definition begins
            break
        words = line.split('#', 1)[0].split()
        if len(words) >= 2 and '=' not in words[1] and '=' not in words[0]:
            names.append(words[1])
    return names


def _copy_into(obj, cls):
    """An instance of the generated class ``cls`` with the fields ``obj`` has (recursively)."""
    msg = cls()
    for name, kind in cls.get_fields_and_field_types().items():
        if not hasattr(obj, name):
            continue
        value = getattr(obj, name)
        inner = kind.split('<', 1)[1].rstrip('>') if kind.startswith('sequence<') else kind
        inner = inner.split('[', 1)[0]
        if '/' in inner:                      # a nested message type, alone or in a sequence
            nested = message_class(_full_type(inner))
            value = ([_copy_into(v, nested) for v in value] if inner != kind
                     else _copy_into(value, nested))
        setattr(msg, name, value)
    return msg


def _full_type(name: str) -> str:
    package, _, rest = name.partition('/')
    return name if rest.startswith('msg/') else f'{package}/msg/{rest}'


def message_class(msgtype: str):
    """The generated Python class of ``pkg/msg/Name``."""
    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


class BagReadError(Exception):
    """A file that is no readable bag at all (one-line error for the scripts, exit code 2)."""


def read_raw(path: str | pathlib.Path) -> tuple[list, dict, str]:
    """The raw CDR messages of a bag, tolerating a truncated file.

    Parameters
    ----------
    path : run folder, bag folder or .mcap file

    Returns
    -------
    messages : list of (topic, timestamp_ns, raw bytes), in log order
    types : {topic: message type}
    note : '' for a complete bag, else how much was recovered and why
    """
    path = pathlib.Path(path)
    if (path / 'bag').is_dir():
        path = path / 'bag'
    try:
        with Reader(path) as reader:
            types = {c.topic: c.msgtype for c in reader.connections}
            schemas = {c.topic: c.msgdef.data if c.msgdef is not None else ''
                       for c in reader.connections}
            messages = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
        return _upgraded(messages, types, schemas), types, ''
    except Exception as err:  # noqa: BLE001 - any rosbags failure: try the MCAP file itself
        first_error = err
    files = [path] if path.suffix == '.mcap' else sorted(path.glob('*.mcap'))
    if not files:
        raise BagReadError(f'{path}: not a bag ({first_error})')
    messages, types, schemas, note = read_mcap_tolerant(files[0], first_error)
    return _upgraded(messages, types, schemas), types, note


def _upgraded(messages: list, types: dict, schemas: dict) -> list:
    """``messages`` with the raw CDR of every topic whose embedded definition is not the
    installed one re-serialized as the installed type (see :func:`read_bag`)."""
    upgrade = {topic: _upgrader(topic, types[topic], schemas.get(topic, '')) for topic in types}
    if not any(upgrade.values()):
        return messages
    return [(topic, t, bytes(serialize_message(upgrade[topic](raw))) if upgrade.get(topic)
             else raw) for topic, t, raw in messages]


def read_mcap_tolerant(file: pathlib.Path, first_error: Exception) -> tuple:
    # A recorder killed mid-run leaves no summary section and maybe half a chunk: the stream
    # reader goes through the chunks in order and the last complete one is where it stops.
    messages, types, schemas = [], {}, {}
    reason = ''
    try:
        with open(file, 'rb') as stream:
            reader = NonSeekingReader(stream)   # the summary at the end may be missing
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                types[channel.topic] = schema.name if schema else ''
                schemas[channel.topic] = schema.data.decode() if schema else ''
                messages.append((channel.topic, message.log_time, bytes(message.data)))
    except Exception as err:  # noqa: BLE001 - the truncation point
        if type(err).__name__ == 'EndOfFile' or isinstance(err, struct.error):
            reason = 'the file ends inside a record'
        else:
            reason = f'{type(err).__name__}: {err}'
    if not messages:
        raise BagReadError(f'{file}: no readable messages ({reason or first_error})')
    note = (f'{file}: recovered {len(messages)} messages up to the last complete chunk'
            + (f' ({reason})' if reason else ''))
    return messages, types, schemas, note
