"""Make an interrupted bag readable again (re-index, like ``ros2 bag reindex`` / ``mcap recover``).

A recorder killed with SIGKILL leaves an MCAP file without summary and footer
(its last chunk possibly cut) and no ``metadata.yaml``. rosbags' AnyReader
needs both: it refuses a folder without ``metadata.yaml`` and an MCAP file
without the end magic. :func:`repair_bag` reads the file record by record with
the ``mcap`` stream reader up to the last complete chunk, writes a finalised
copy (summary, chunk indexes, statistics, footer) in its place and regenerates
``metadata.yaml`` from it. The original is kept as ``<name>.mcap.orig``.
"""
from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer as McapWriter

from flightwind_ros import __version__
from .writer import message_definition, write_metadata

log = logging.getLogger("flightwind.bag")

MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass
class RepairReport:
    """What :func:`repair_bag` found and did."""

    path: Path
    repaired: bool
    messages: int
    topics: dict
    reason: str


def mcap_files(bag: Path) -> list[Path]:
    """The MCAP files of a bag folder (or the file itself)."""
    bag = Path(bag)
    if bag.is_file():
        return [bag]
    return sorted(p for p in bag.glob("*.mcap"))


def is_finalised(mcap: Path) -> bool:
    """True when the MCAP file ends with a footer and the closing magic."""
    size = mcap.stat().st_size
    if size < 8 + 37:
        return False
    with open(mcap, "rb") as fh:
        fh.seek(-8, os.SEEK_END)
        return fh.read(8) == MCAP_MAGIC


def needs_repair(bag: str | os.PathLike) -> bool:
    """True when ``bag`` lacks metadata.yaml or holds an MCAP file that was not finalised."""
    bag = Path(bag)
    files = mcap_files(bag)
    if not files:
        return False
    if bag.is_dir() and not (bag / "metadata.yaml").is_file():
        return True
    return not all(is_finalised(f) for f in files)


def _salvage(src: Path, dst: Path) -> tuple:
    """Copy every complete record of ``src`` into a finalised MCAP ``dst``.

    Returns (messages, {topic: count}, {topic: (msgtype, qos, hash)}, first log ns, last log ns).
    """
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    new_schema: dict[int, int] = {}
    new_channel: dict[int, int] = {}
    counts: dict[str, int] = {}
    info: dict[str, tuple] = {}
    n = 0
    start = end = None
    with open(src, "rb") as fin, open(dst, "wb") as fout:
        w = McapWriter(fout, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library=f"flightwind_ros-{__version__} (repaired)")
        reader = StreamReader(fin, skip_magic=False, emit_chunks=False, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                    if rec.id not in new_schema:
                        new_schema[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                    if rec.id not in new_channel:
                        new_channel[rec.id] = w.register_channel(rec.topic, rec.message_encoding,
                                                                 new_schema.get(rec.schema_id, 0),
                                                                 dict(rec.metadata))
                        sch = schemas.get(rec.schema_id)
                        msgtype = sch.name if sch else ""
                        qos = yaml.safe_load(rec.metadata.get("offered_qos_profiles", "") or "[]") or []
                        try:
                            h = message_definition(msgtype)[1]
                        except KeyError:
                            h = ""
                        info[rec.topic] = (msgtype, qos, h)
                        counts.setdefault(rec.topic, 0)
                elif isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is None:
                        continue
                    w.add_message(new_channel[rec.channel_id], rec.log_time, rec.data,
                                  rec.publish_time, rec.sequence)
                    counts[ch.topic] += 1
                    n += 1
                    start = rec.log_time if start is None else min(start, rec.log_time)
                    end = rec.log_time if end is None else max(end, rec.log_time)
                elif isinstance(rec, Footer):
                    break
        except (McapError, EOFError, ValueError, OSError) as exc:
            log.info("%s: stopped reading at a damaged or incomplete record (%s)", src, exc)
        w.finish()
    return n, counts, info, start, end


def repair_bag(bag: str | os.PathLike) -> RepairReport:
    """Re-index an interrupted bag folder in place; a no-op (``repaired=False``) if it is intact."""
    bag = Path(bag)
    files = mcap_files(bag)
    if not files:
        raise FileNotFoundError(f"{bag}: no .mcap file found")
    folder = bag if bag.is_dir() else bag.parent
    if not needs_repair(folder):
        return RepairReport(folder, False, -1, {}, "intact")
    total = 0
    all_counts: dict[str, int] = {}
    all_info: dict[str, tuple] = {}
    t0 = t1 = None
    for f in files:
        if is_finalised(f):
            reason_file = "finalised"
            tmp = f.with_suffix(".mcap.count")
            n, counts, info, s, e = _salvage(f, tmp)
            tmp.unlink()
        else:
            reason_file = "unfinished"
            tmp = f.with_suffix(".mcap.repaired")
            n, counts, info, s, e = _salvage(f, tmp)
            os.replace(f, f.with_suffix(".mcap.orig"))
            os.replace(tmp, f)
        log.info("%s: %s, %d messages recovered", f, reason_file, n)
        total += n
        for k, v in counts.items():
            all_counts[k] = all_counts.get(k, 0) + v
        all_info.update(info)
        if s is not None:
            t0 = s if t0 is None else min(t0, s)
            t1 = e if t1 is None else max(t1, e)
    custom = {}
    old = folder / "metadata.yaml"
    if old.is_file():
        try:
            custom = (yaml.safe_load(old.read_text())["rosbag2_bagfile_information"].get("custom_data") or {})
        except Exception:  # a damaged metadata file is replaced wholesale
            custom = {}
    custom["repaired_by"] = f"flightwind_ros-{__version__}"
    write_metadata(folder, [f.name for f in files],
                   [(t, all_info[t][0], all_info[t][1], all_info[t][2], c) for t, c in all_counts.items()],
                   t0, t1, custom)
    return RepairReport(folder, True, total, all_counts, "re-indexed")
