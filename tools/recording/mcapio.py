"""MCAP at the record level: scan a file, however it ends, and write records into a new one.

The standard reader wants a finished file (summary, index) or raises at the first short record.
A recording whose writer was killed ends anywhere, so :func:`scan` frames the records itself
(``opcode u8 | length u64 LE | body``, after the 8-byte magic), parses each body with the
``mcap`` record classes, and stops at the first record that is cut off or does not parse, saying
where and why. Chunked files are read too (chunks are expanded in place).

Only the data section counts as content: header, schemas, channels, messages, attachments and
metadata, in file order. The summary section (repeated schemas and channels, indexes,
statistics) is skipped; a ``Footer`` followed by the closing magic makes the file *complete*.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer

MAGIC = b"\x89MCAP0\r\n"
RECORD_HEADER_BYTES = 9  # opcode (1) + length (8)
GIVE = "give a recording written by `commap world` or `commap demo`"
MAX_FILE_BYTES = 1 << 31  # a recording is read whole; runs are far smaller than this
_PARSERS: dict[int, Any] = {
    Opcode.HEADER: Header.read,
    Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read,
    Opcode.ATTACHMENT: Attachment.read,
    Opcode.METADATA: Metadata.read,
    Opcode.CHUNK: Chunk.read,
    Opcode.DATA_END: DataEnd.read,
    Opcode.FOOTER: Footer.read,
}
CONTENT = (Header, Schema, Channel, Message, Attachment, Metadata)


class McapFileError(Exception):
    """A file that is not an MCAP file at all (empty, wrong magic, no header, too large)."""


@dataclass(frozen=True, slots=True)
class Located:
    """A content record and the byte offset of the record (or of the chunk) that held it."""

    offset: int
    record: McapRecord


@dataclass
class Scan:
    """What :func:`scan` could read: the content records in order, and how the file ended."""

    path: Path
    size: int
    records: list[Located] = field(default_factory=list)
    complete: bool = False  # a footer and the closing magic were read
    stop: str | None = None  # why reading stopped early (None when complete)
    readable_bytes: int = 0  # bytes up to the end of the last record read

    @property
    def header(self) -> Header:
        first = self.records[0].record
        assert isinstance(first, Header)
        return first

    def of(self, kind: type[McapRecord]) -> list[Any]:
        return [r.record for r in self.records if isinstance(r.record, kind)]


def _name(op: int) -> str:
    try:
        return Opcode(op).name.lower()
    except ValueError:
        return f"opcode 0x{op:02x}"


def _parse(op: int, body: bytes) -> McapRecord | None:
    stream = ReadDataStream(io.BytesIO(body))
    if op == Opcode.MESSAGE:
        if len(body) < 22:
            raise ValueError(f"a message record needs at least 22 bytes, has {len(body)}")
        return Message.read(stream, len(body))
    parse = _PARSERS.get(op)
    rec: McapRecord | None = parse(stream) if parse else None
    if rec is not None and stream.count > len(body):
        raise ValueError(f"the body is {len(body)} bytes but its fields need {stream.count}")
    return rec


def scan(path: str | Path) -> Scan:
    """Every readable content record of ``path``; raises :class:`McapFileError` if none can be."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:
            raise McapFileError(f"{p}: {size} bytes is over the {MAX_FILE_BYTES}-byte limit")
        data = p.read_bytes()
    except OSError as exn:
        raise McapFileError(f"{p}: cannot read it: {exn.strerror or exn}") from None
    if not data:
        raise McapFileError(
            f"{p}: the file is empty (0 bytes): its writer wrote nothing (a wrong path?); {GIVE}"
        )
    if data[: len(MAGIC)] != MAGIC:
        raise McapFileError(
            f"{p}: not an MCAP file (it does not start with the MCAP magic {MAGIC!r}); {GIVE}"
        )
    out = Scan(p, len(data), readable_bytes=len(MAGIC))
    pos, in_data = len(MAGIC), True
    while pos < len(data):
        if len(data) - pos < RECORD_HEADER_BYTES:
            out.stop = f"the record header at byte {pos} is cut off"
            break
        op = data[pos]
        length = int.from_bytes(data[pos + 1 : pos + RECORD_HEADER_BYTES], "little")
        end = pos + RECORD_HEADER_BYTES + length
        if end > len(data):
            out.stop = (
                f"the {_name(op)} record at byte {pos} declares {length} bytes but only "
                f"{len(data) - pos - RECORD_HEADER_BYTES} are in the file (cut off)"
            )
            break
        try:
            rec = _parse(op, data[pos + RECORD_HEADER_BYTES : end])
            inner = breakup_chunk(rec) if isinstance(rec, Chunk) else [rec]
        except Exception as exn:  # mcap's readers raise several types on malformed bodies
            out.stop = f"the {_name(op)} record at byte {pos} does not parse: {exn}"
            break
        if not out.records and not isinstance(rec, Header):
            raise McapFileError(
                f"{p}: the first record is a {_name(op)}, not the MCAP header; {GIVE}"
            )
        if isinstance(rec, DataEnd):
            in_data = False
        if in_data:
            out.records += [Located(pos, r) for r in inner if isinstance(r, CONTENT)]
        pos = out.readable_bytes = end
        if isinstance(rec, Footer):
            out.complete = data[pos : pos + len(MAGIC)] == MAGIC
            out.stop = None if out.complete else "the footer is not followed by the closing magic"
            break
    else:
        out.stop = "the file ends without a footer (the writer did not finish)"
    if not out.records:
        raise McapFileError(f"{p}: no MCAP header could be read ({out.stop}); {GIVE}")
    return out


class RecordWriter:
    """A new, chunked and indexed MCAP file that content records are copied into.

    Schema and channel ids are renumbered as they are registered; messages refer to the ids of
    the source. Uncompressed, so it needs no codec beyond ``mcap`` itself.
    """

    def __init__(self, path: str | Path, header: Header) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb")  # noqa: SIM115 - closed in finish()
        self.writer = Writer(self._fh, compression=CompressionType.NONE)
        self.writer.start(profile=header.profile, library=header.library)
        self._schemas: dict[int, int] = {0: 0}
        self._channels: dict[int, int] = {}
        self.messages = 0

    def copy(self, rec: McapRecord) -> None:
        """Copy one content record (a Header is skipped: it was written by the constructor)."""
        w = self.writer
        if isinstance(rec, Schema):
            self._schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
        elif isinstance(rec, Channel):
            schema = self._schemas.get(rec.schema_id, 0)
            ch = w.register_channel(rec.topic, rec.message_encoding, schema, dict(rec.metadata))
            self._channels[rec.id] = ch
        elif isinstance(rec, Message):
            if rec.channel_id not in self._channels:
                return  # a message of an unknown channel cannot be attributed: not copied
            w.add_message(
                self._channels[rec.channel_id],
                rec.log_time,
                rec.data,
                rec.publish_time,
                rec.sequence,
            )
            self.messages += 1
        elif isinstance(rec, Attachment):
            w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
        elif isinstance(rec, Metadata):
            w.add_metadata(rec.name, dict(rec.metadata))

    def channel(self, topic: str, encoding: str, schema: int = 0) -> int:
        """Register a new channel (not from the source); returns its id in the new file."""
        return self.writer.register_channel(topic, encoding, schema)

    def finish(self) -> None:
        self.writer.finish()
        self._fh.close()
