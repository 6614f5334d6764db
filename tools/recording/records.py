"""``commap list``, ``get`` and ``du``: an MCAP file's records, as the ``mcap`` CLI shows them.

These read any MCAP file that :func:`tools.recording.mcapio.scan` reads (a commap recording or
not, finished or cut short; a damaged one too, after saying so), never the run: the rows come
from the records themselves.

- ``list chunks``: offset, compression, bytes stored and uncompressed, messages, log times;
- ``list schemas``: id, name, encoding, bytes (a live recording has none: its payloads are
  msgpack and bit-packed, named by the channel's message encoding; ``commap export`` adds the
  Foxglove JSON Schemas);
- ``list channels``: id, topic, message encoding, schema id, messages;
- ``list attachments``: name, media type, log and creation times, bytes, offset;
- ``list metadata``: name and keys;
- ``get attachment --name N``: the attachment's bytes (the true map: ``truth.npy``, which
  ``numpy.load`` reads); ``get metadata --name N``: the record's keys as JSON;
- ``du``: the bytes per topic (payloads, their share, the mean message) and per record kind.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

from mcap.records import Attachment, Channel, Message, Metadata, Schema

from .mcapio import McapFileError, Scan, scan
from .model import OptionError, RecordingError


def read(path: str) -> Scan:
    try:
        return scan(path)
    except McapFileError as exn:
        raise RecordingError(str(exn)) from None


def _chunk_times(sc: Scan) -> dict[int, tuple[int, int]]:
    """Each chunk's first and last message log time, by the chunk's offset."""
    out: dict[int, tuple[int, int]] = {}
    for loc in sc.records:
        if isinstance(loc.record, Message):
            t = loc.record.log_time
            lo, hi = out.get(loc.offset, (t, t))
            out[loc.offset] = (min(lo, t), max(hi, t))
    return out


def listing(sc: Scan, kind: str) -> list[dict[str, Any]]:
    """The rows of ``commap list KIND`` (module docstring)."""
    if kind == "chunks":
        times = _chunk_times(sc)
        return [
            {
                "offset": c.offset,
                "compression": c.compression or "none",
                "compressed_bytes": c.compressed,
                "uncompressed_bytes": c.uncompressed,
                "messages": c.messages,
                "start": times.get(c.offset, (None, None))[0],
                "end": times.get(c.offset, (None, None))[1],
            }
            for c in sc.chunks
        ]
    if kind == "schemas":
        return [
            {"id": s.id, "name": s.name, "encoding": s.encoding, "bytes": len(s.data)}
            for s in sc.of(Schema)
        ]
    if kind == "channels":
        counts = Counter(m.channel_id for m in sc.of(Message))
        return [
            {
                "id": c.id,
                "topic": c.topic,
                "message_encoding": c.message_encoding,
                "schema_id": c.schema_id,
                "messages": counts[c.id],
            }
            for c in sc.of(Channel)
        ]
    if kind == "attachments":
        return [
            {
                "name": a.name,
                "media_type": a.media_type,
                "log_time": a.log_time,
                "create_time": a.create_time,
                "bytes": len(a.data),
                "offset": loc.offset,
            }
            for loc in sc.records
            if isinstance(a := loc.record, Attachment)
        ]
    if kind == "metadata":
        return [{"name": m.name, "keys": sorted(m.metadata)} for m in sc.of(Metadata)]
    raise OptionError(
        f"list {kind!r}: choose one of chunks, schemas, channels, attachments, metadata"
    )


def attachment(sc: Scan, name: str) -> bytes:
    """The data of the one attachment named ``name``; :class:`OptionError` if none or several."""
    found = [a for a in sc.of(Attachment) if a.name == name]
    if len(found) != 1:
        names = ", ".join(sorted({a.name for a in sc.of(Attachment)})) or "none"
        how = "no" if not found else f"{len(found)}"
        raise OptionError(f"{sc.path} has {how} attachment named {name!r} (it has: {names})")
    return bytes(found[0].data)


def metadata(sc: Scan, name: str) -> dict[str, str]:
    found = [m for m in sc.of(Metadata) if m.name == name]
    if len(found) != 1:
        names = ", ".join(sorted({m.name for m in sc.of(Metadata)})) or "none"
        how = "no" if not found else f"{len(found)}"
        raise OptionError(f"{sc.path} has {how} metadata record named {name!r} (it has: {names})")
    return dict(found[0].metadata)


@dataclass(frozen=True, slots=True)
class TopicSize:
    topic: str
    messages: int
    bytes: int  # payload bytes (what the robots sent)
    share: float  # of every message's payload bytes


def du(sc: Scan) -> dict[str, Any]:
    """Space per topic and per record kind (``mcap du``'s two tables), from the records."""
    topic_of = {c.id: c.topic for c in sc.of(Channel)}
    n: Counter[str] = Counter()
    size: Counter[str] = Counter()
    for m in sc.of(Message):
        t = topic_of.get(m.channel_id, f"channel {m.channel_id}")
        n[t] += 1
        size[t] += len(m.data)
    total = sum(size.values())
    topics = [
        TopicSize(t, n[t], size[t], size[t] / total if total else 0.0)
        for t in sorted(size, key=lambda t: (-size[t], t))
    ]
    kinds = {
        "message payloads": total,
        "attachments": sum(len(a.data) for a in sc.of(Attachment)),
        "metadata": sum(len(k) + len(v) for m in sc.of(Metadata) for k, v in m.metadata.items()),
        "schemas": sum(len(s.data) for s in sc.of(Schema)),
    }
    return {
        "file_bytes": sc.size,
        "chunks": len(sc.chunks),
        "chunk_bytes_stored": sum(c.compressed for c in sc.chunks),
        "chunk_bytes_uncompressed": sum(c.uncompressed for c in sc.chunks),
        "kinds": kinds,
        "topics": [
            {"topic": t.topic, "messages": t.messages, "bytes": t.bytes, "share": t.share}
            for t in topics
        ],
    }
