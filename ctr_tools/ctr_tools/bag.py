"""``ctr bag info`` and reading a bag's messages back (rosbags ``AnyReader``).

A bag carries the definitions of its types, so reading needs no installed message packages:
``read_topics`` registers them from the bag and yields rosbags message objects.
"""

from __future__ import annotations

import datetime
from pathlib import Path
from typing import Iterator

from ctr_tools.cli_util import InputError, emit

REINDEX_HINT = "`ctr bag reindex` rebuilds a bag whose recorder was killed"


def _damaged(path, what, err, hint="") -> InputError:
    reason = " ".join(str(err).split()) or type(err).__name__
    return InputError(f"bag {str(path)!r}: {what} ({reason}){hint}")


def check_bag(path) -> Path:
    """``path`` as a Path if it is a rosbag2 directory that was closed; clear errors otherwise."""
    path = Path(path)
    if not path.is_dir():
        what = "is a file, expected a bag directory" if path.exists() else "no such directory"
        raise InputError(f"bag {str(path)!r}: {what}")
    if not (path / "metadata.yaml").is_file():
        stray = sorted(p.name for p in path.glob("*.mcap")) + sorted(
            p.name for p in path.glob("*.db3")
        )
        hint = (
            f"; it holds {', '.join(stray)}: the recording was not closed (killed?); "
            f"{REINDEX_HINT}"
            if stray
            else ""
        )
        raise InputError(f"bag {str(path)!r}: not a rosbag2 directory (no metadata.yaml{hint})")
    return path


def read_metadata(path) -> dict:
    """The ``rosbag2_bagfile_information`` of bag ``path``, checked for what the readers need."""
    import yaml

    path = check_bag(path)
    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8"))
        info = info["rosbag2_bagfile_information"]
        files = [str(name) for name in info["relative_file_paths"]]
        fields = (info["storage_identifier"], int(info["version"]), int(info["message_count"]))
    except (yaml.YAMLError, UnicodeDecodeError, KeyError, TypeError, ValueError) as err:
        raise _damaged(path, "metadata.yaml is not rosbag2 metadata", err,
                       f"; {REINDEX_HINT}") from None
    if not files or fields[0] not in ("mcap", "sqlite3"):
        raise InputError(f"bag {str(path)!r}: metadata.yaml names no MCAP or SQLite3 files")
    for name in files:
        if not (path / name).is_file():
            raise InputError(f"bag {str(path)!r}: metadata.yaml names {name}, which is missing")
    return info


def bag_summary(path) -> dict:
    """What ``ros2 bag info`` shows, as a dict in SI units (times in s since the epoch)."""
    from rosbags.rosbag2 import Reader

    info = read_metadata(path)
    path = Path(path)
    files = [path / name for name in info["relative_file_paths"]]
    try:
        with Reader(path) as reader:
            topics = {}
            for conn in reader.connections:  # one topic may have several connections
                entry = topics.setdefault(
                    conn.topic,
                    {
                        "name": conn.topic,
                        "type": conn.msgtype,
                        "count": 0,
                        "serialization_format": conn.ext.serialization_format,
                    },
                )
                entry["count"] += conn.msgcount
            count = reader.message_count
            start, end = (reader.start_time, reader.end_time) if count else (0, 0)
    except Exception as err:  # rosbags fails anywhere on a damaged file (lengths, UTF-8, ...)
        raise _damaged(path, "cannot be read: truncated or corrupt", err) from None
    return {
        "path": str(path),
        "files": [f.name for f in files],
        "size_bytes": sum(f.stat().st_size for f in files if f.exists()),
        "storage": info["storage_identifier"],
        "version": info["version"],
        "ros_distro": info.get("ros_distro") or "",
        "duration_s": (end - start) * 1e-9,
        "start_s": start * 1e-9,
        "end_s": end * 1e-9,
        "messages": count,
        "topics": sorted(topics.values(), key=lambda t: t["name"]),
    }


def verify_bag(path, summary: dict) -> None:
    """Read and decode every message of the bag; a damaged one is an InputError naming it.

    The summary (index, metadata) of a bag can be intact while its data is not: ``bag info``
    reads the data too, so that it does not call a bag good that ``bag plot`` cannot read.
    """
    from tqdm import tqdm

    counts = dict.fromkeys((t["name"] for t in summary["topics"]), 0)
    messages = tqdm(read_topics(path, list(counts)), total=summary["messages"], unit="msg",
                    desc="checking", unit_scale=True, disable=None, leave=False, mininterval=0.5)
    for topic, _stamp, _msg in messages:
        counts[topic] += 1
    for entry in summary["topics"]:
        if counts[entry["name"]] != entry["count"]:
            raise InputError(
                f"bag {str(path)!r}: {entry['name']} has {counts[entry['name']]} readable "
                f"messages, the index says {entry['count']}: the file is damaged")


def _when(t_s: float) -> str:
    stamp = datetime.datetime.fromtimestamp(t_s)
    return f"{stamp:%b %d %Y %H:%M:%S}.{stamp.microsecond // 1000:03d} ({t_s:.3f})"


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024


def bag_info_text(s: dict) -> str:
    width = max((len(t["name"]) for t in s["topics"]), default=0)
    tw = max((len(t["type"]) for t in s["topics"]), default=0)
    cw = max((len(str(t["count"])) for t in s["topics"]), default=0)
    lines = [
        f"Files:             {', '.join(s['files'])}",
        f"Bag size:          {_size(s['size_bytes'])}",
        f"Storage id:        {s['storage']}",
        f"ROS Distro:        {s['ros_distro']}",
        f"Duration:          {s['duration_s']:.3f}s",
        f"Start:             {_when(s['start_s'])}" if s["messages"] else "Start:             -",
        f"End:               {_when(s['end_s'])}" if s["messages"] else "End:               -",
        f"Messages:          {s['messages']}",
    ]
    for i, t in enumerate(s["topics"]):
        head = "Topic information: " if i == 0 else " " * 19
        lines.append(
            f"{head}Topic: {t['name']:<{width}} | Type: {t['type']:<{tw}} | "
            f"Count: {t['count']:>{cw}} | Serialization Format: {t['serialization_format']}"
        )
    if not s["topics"]:
        lines.append("Topic information: ")
    return "\n".join(lines)


def bag_info(args) -> int:
    summary = bag_summary(args.bag)
    verify_bag(args.bag, summary)
    emit(args, summary, bag_info_text(summary))
    return 0


def read_topics(path, topics) -> Iterator[tuple[str, int, object]]:
    """``(topic, receive time ns, message)`` for the messages of ``topics`` in time order.

    Message types come from the definitions stored in the bag.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = check_bag(path)
    wanted = set(topics)
    done = 0
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            connections = [c for c in reader.connections if c.topic in wanted]
            for conn, timestamp, raw in reader.messages(connections):
                message = reader.deserialize(raw, conn.msgtype)
                yield conn.topic, timestamp, message
                done += 1
    except Exception as err:  # rosbags fails anywhere on a damaged file (lengths, UTF-8, ...)
        raise _damaged(path, f"cannot be read after {done} messages: truncated or corrupt",
                       err) from None
