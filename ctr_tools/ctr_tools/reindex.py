"""``ctr bag reindex DIR``: make a bag whose recorder was killed readable again (ros2 bag reindex).

A recorder that dies leaves its MCAP file without summary and footer and the directory without
``metadata.yaml``. :func:`scan_mcap` reads the file's records in order (MCAP format, mcap.dev
spec: magic, then ``opcode u8, length u64, body``), chunks included, and stops at the first
record the file does not hold whole; :func:`reindex` writes what it recovered into a complete MCAP
file with rosbags' ``Writer`` (rosbag2 metadata version 8, the message definitions and QoS of the
recording) and only then puts it in place, the original kept beside it as ``NAME.orig``.
"""

from __future__ import annotations

import shutil
import struct
from dataclasses import dataclass, field
from pathlib import Path

from ctr_tools.cli_util import InputError, emit

MAGIC = b"\x89MCAP0\r\n"
OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_DATA_END = 0x02, 3, 4, 5, 6, 0x0F
RECORD_HEAD = struct.Struct("<BQ")  # opcode, body length
CHUNK_HEAD = struct.Struct("<QQQI")  # message start, end time, uncompressed size, crc
MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel, sequence, log time, publish time
BAG_VERSION = 8


@dataclass
class Recovered:
    """What a linear read of an MCAP file found."""

    schemas: dict = field(default_factory=dict)  # id -> (name, encoding, definition)
    channels: dict = field(default_factory=dict)  # id -> (topic, schema id, encoding, metadata)
    messages: list = field(default_factory=list)  # (channel id, log time ns, data)
    complete: bool = False  # the data section ended as written (not cut off)


class _Body:
    """A cursor over one record's body."""

    def __init__(self, data):
        self.data, self.at = data, 0

    def take(self, size):
        if self.at + size > len(self.data):
            raise ValueError("record shorter than its fields")
        self.at += size
        return self.data[self.at - size:self.at]

    def u16(self):
        return struct.unpack("<H", self.take(2))[0]

    def u32(self):
        return struct.unpack("<I", self.take(4))[0]

    def string(self):
        return bytes(self.take(self.u32())).decode("utf-8")

    def string_map(self):
        body = _Body(self.take(self.u32()))
        pairs = {}
        while body.at < len(body.data):
            key = body.string()
            pairs[key] = body.string()
        return pairs


def _scan(data, out: Recovered, nested=False) -> bool:
    """Read the records of ``data`` into ``out``; True when they end as written (a file: in its
    data-end record or footer)."""
    from rosbags.rosbag2.storage_mcap import DECOMPRESSORS

    at = 0
    while at + RECORD_HEAD.size <= len(data):
        op, size = RECORD_HEAD.unpack_from(data, at)
        body = data[at + RECORD_HEAD.size:at + RECORD_HEAD.size + size]
        if len(body) < size:
            return False  # the last record was cut off
        at += RECORD_HEAD.size + size
        if op in (OP_FOOTER, OP_DATA_END):
            return True
        cursor = _Body(body)
        if op == OP_SCHEMA:
            key, name, encoding = cursor.u16(), cursor.string(), cursor.string()
            out.schemas[key] = (name, encoding, bytes(cursor.take(cursor.u32())).decode("utf-8"))
        elif op == OP_CHANNEL:
            key, schema, topic, encoding = (cursor.u16(), cursor.u16(), cursor.string(),
                                            cursor.string())
            out.channels[key] = (topic, schema, encoding, cursor.string_map())
        elif op == OP_MESSAGE:
            channel, _sequence, log_time, _published = MESSAGE_HEAD.unpack_from(body)
            out.messages.append((channel, log_time, bytes(body[MESSAGE_HEAD.size:])))
        elif op == OP_CHUNK and not nested:
            _start, _end, size, _crc = CHUNK_HEAD.unpack(cursor.take(CHUNK_HEAD.size))
            compression = cursor.string()
            compressed = cursor.take(struct.unpack("<Q", cursor.take(8))[0])
            if compression not in DECOMPRESSORS:
                raise ValueError(f"chunk compression {compression!r} is not supported")
            _scan(memoryview(DECOMPRESSORS[compression](bytes(compressed), size)), out, True)
    return nested  # a chunk ends with its data; a file without its data-end record was cut off


def scan_mcap(path) -> Recovered:
    """The schemas, channels and messages that the MCAP file ``path`` holds whole."""
    data = memoryview(Path(path).read_bytes())
    if bytes(data[:len(MAGIC)]) != MAGIC:
        raise InputError(f"{path}: not an MCAP file (no MCAP magic at its start)")
    out = Recovered()
    try:
        out.complete = _scan(data[len(MAGIC):], out)
    except (ValueError, UnicodeDecodeError, struct.error) as err:
        raise InputError(f"{path}: damaged MCAP record ({err})") from None
    return out


def _rewrite(recovered: Recovered, target: Path) -> dict:
    """Write ``recovered`` as a new bag directory ``target``; returns {topic: messages}."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.metadata import parse_qos
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    writer = Writer(target, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connections, counts = {}, {}
    for key, (topic, schema, encoding, metadata) in recovered.channels.items():
        if schema not in recovered.schemas:
            continue  # its schema record was lost: its messages cannot be described
        type_name, _format, definition = recovered.schemas[schema]
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(definition, type_name))
        connections[key] = writer.add_connection(
            topic, type_name, msgdef=definition, rihs01=store.hash_rihs01(type_name),
            serialization_format=encoding,
            offered_qos_profiles=parse_qos(metadata.get("offered_qos_profiles", "")))
        counts[topic] = 0
    for channel, log_time, data in recovered.messages:
        if channel in connections:
            writer.write(connections[channel], log_time, data)
            counts[connections[channel].topic] += 1
    writer.close()
    return counts


def reindex(bag) -> dict:
    """Rebuild bag directory ``bag`` (one MCAP file) so that it reads again; returns a summary."""
    bag = Path(bag)
    if not bag.is_dir():
        raise InputError(f"bag {str(bag)!r}: no such directory")
    files = sorted(bag.glob("*.mcap"))
    if len(files) != 1:
        found = ", ".join(f.name for f in files) or "none"
        raise InputError(f"bag {str(bag)!r}: expected one .mcap file to reindex, found {found}")
    source = files[0]
    recovered = scan_mcap(source)
    work = bag / ".reindex"
    shutil.rmtree(work, ignore_errors=True)
    try:
        counts = _rewrite(recovered, work / bag.name)
        backup = source.with_name(source.name + ".orig")
        if backup.exists():  # reindexed before: the first original stays
            source.unlink()
        else:
            source.replace(backup)
        (work / bag.name / f"{bag.name}.mcap").replace(bag / f"{bag.name}.mcap")
        (work / bag.name / "metadata.yaml").replace(bag / "metadata.yaml")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return {"path": str(bag), "file": f"{bag.name}.mcap", "original": backup.name,
            "complete": recovered.complete, "messages": sum(counts.values()), "topics": counts}


def bag_reindex(args) -> int:
    summary = reindex(args.bag)
    state = "complete" if summary["complete"] else "cut off (the recorder was killed)"
    lines = [f"reindexed {summary['path']}: {summary['messages']} messages on "
             f"{len(summary['topics'])} topics recovered; the file was {state}; original kept "
             f"as {summary['original']}"]
    lines += [f"  {topic}: {count}" for topic, count in summary["topics"].items()]
    emit(args, summary, "\n".join(lines))
    return 0
