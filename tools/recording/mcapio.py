"""MCAP at the record level: read a file however it ends, check every CRC, write a new one.

:func:`scan` reads the records with ``mcap.stream_reader.StreamReader`` (chunks emitted whole, so
each record has its byte offset). A record that does not parse but whose declared length lands
on the next record (a flipped bit in a metadata string) is left out, a problem, and reading goes
on after it (at most :data:`MAX_SKIPPED` times); reading stops at a record that is cut off or
whose length leads nowhere, saying where and why. It checks what the stream reader leaves to
its caller: each chunk's CRC (of its uncompressed records), each attachment's CRC, the
data-section CRC (in DataEnd), the summary CRC (in the Footer), the closing magic and trailing
bytes, and that no summary-only record sits in the data section. A mismatch is a *problem*
(the file is damaged: the tools refuse it); a CRC field left at 0 by its writer is a *note*
(the file cannot be checked there).

Only the data section counts as content: header, schemas, channels, messages, attachments and
metadata, in file order. A record whose own CRC fails is not content: the messages of such a
chunk and such an attachment are dropped (and it is a problem), so nothing copies them on with a
fresh CRC (``commap recover``).
:class:`RecordWriter` writes what live recordings are: chunked, zstd, every CRC, indexed.
"""

from __future__ import annotations

import io
import os
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    MessageIndex,
    Metadata,
    Schema,
)
from mcap.records import Statistics as McapStatistics
from mcap.stream_reader import StreamReader, breakup_chunk, get_chunk_data_stream
from mcap.writer import CompressionType, Writer

MAGIC = b"\x89MCAP0\r\n"
RECORD_HEADER_BYTES = 9  # opcode (1) + length (8)
FOOTER_BYTES = RECORD_HEADER_BYTES + 20  # summary_start, summary_offset_start (8 + 8), crc (4)
GIVE = "give a recording written by `commap world` or `commap demo`"
MAX_FILE_BYTES = 1 << 31  # a recording is read whole; runs are far smaller than this
CHUNK_BYTES = 1024 * 1024  # offline outputs: mcap's default; bigger chunks compress better
CONTENT = (Header, Schema, Channel, Message, Attachment, Metadata)
DATA_SECTION = (*CONTENT, Chunk, MessageIndex, DataEnd)


class McapFileError(Exception):
    """A file that is not an MCAP file at all (empty, wrong magic, no header, too large)."""


@dataclass(frozen=True, slots=True)
class Located:
    """A content record and the byte offset of the record (or of the chunk) that held it."""

    offset: int
    record: McapRecord


@dataclass(frozen=True, slots=True)
class ChunkStat:
    offset: int
    compression: str
    compressed: int  # bytes stored
    uncompressed: int
    messages: int


@dataclass
class Scan:
    """What :func:`scan` could read: content records in order, how the file ended, its CRCs."""

    path: Path
    size: int
    records: list[Located] = field(default_factory=list)
    complete: bool = False  # a footer and the closing magic were read
    stop: str | None = None  # why reading stopped early (None when complete)
    readable_bytes: int = 0  # bytes up to the end of the last record read
    problems: list[str] = field(default_factory=list)  # damage: a CRC fails, bytes after the end
    notes: list[str] = field(default_factory=list)  # what cannot be checked (a CRC left at 0)
    chunks: list[ChunkStat] = field(default_factory=list)
    summary: list[McapRecord] = field(default_factory=list)  # records after DataEnd
    footer: Footer | None = None
    crcs_checked: int = 0
    data_complete: bool = False  # the DataEnd was read: every content record was seen
    summary_sound: bool = False  # the summary section was read and its CRC matches

    @property
    def header(self) -> Header:
        first = self.records[0].record
        assert isinstance(first, Header)
        return first

    @property
    def damaged(self) -> bool:
        return bool(self.problems)

    @property
    def cut(self) -> bool:
        """Some bytes were not read as whole records (a cut-off or unparsable record)."""
        return self.stop is not None and self.readable_bytes < self.size

    def of(self, kind: type[McapRecord]) -> list[Any]:
        return [r.record for r in self.records if isinstance(r.record, kind)]


MAX_QUOTED = 40  # characters of a recorded string quoted in a line
MAX_WHY = 160  # characters of a parser's complaint quoted in a line
MAX_SKIPPED = 16  # records that do not parse but whose length is sound, skipped before giving up


def excerpt(text: object, limit: int = MAX_QUOTED) -> str:
    """``repr`` of a recorded value cut to ``limit`` characters: a damaged name or summary
    string is quoted, never printed whole (a flipped bit can make it kilobytes of escapes)."""
    shown = repr(text)
    return shown if len(shown) <= limit else shown[: limit - 3] + "..."


def plain(text: str, limit: int = MAX_QUOTED) -> str:
    """``text`` as it is when it is short and printable, else its :func:`excerpt`."""
    return text if len(text) <= limit and text.isprintable() else excerpt(text, limit)


def why(exn: BaseException) -> str:
    """An exception as a short line: its type and message, never its ``repr`` (a
    ``UnicodeDecodeError``'s holds every byte of the string that failed)."""
    text = f"{type(exn).__name__}: {exn}"
    return text if len(text) <= MAX_WHY else text[: MAX_WHY - 3] + "..."


def _name(op: int) -> str:
    try:
        return Opcode(op).name.lower()
    except ValueError:
        return f"opcode 0x{op:02x}"


def _reader(bio: io.BytesIO, size: int, skip_magic: bool) -> Iterator[McapRecord]:
    """The records from ``bio``'s position on (chunks whole, no record larger than the file)."""
    return iter(
        StreamReader(bio, skip_magic=skip_magic, emit_chunks=True, record_size_limit=size).records
    )


def _declared_end(data: bytes, start: int) -> int:
    """Where the record at ``start`` ends by its length field."""
    length = int.from_bytes(data[start + 1 : start + RECORD_HEADER_BYTES], "little")
    return start + RECORD_HEADER_BYTES + length


def _starts_record(data: bytes, at: int) -> bool:
    """A record can start at ``at``: the closing magic, or a known opcode whose declared length
    fits in the file (so a skip lands on the next record, not in the middle of garbage)."""
    if data[at:] == MAGIC:
        return True
    if len(data) - at < RECORD_HEADER_BYTES:
        return False
    try:
        Opcode(data[at])
    except ValueError:
        return False
    length = int.from_bytes(data[at + 1 : at + RECORD_HEADER_BYTES], "little")
    return length <= len(data) - at - RECORD_HEADER_BYTES


def _read(p: Path) -> bytes:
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
    return data


def _crc(out: Scan, what: str, stored: int, actual: int) -> None:
    if stored == 0:
        out.notes.append(f"{what} has no CRC (0): its bytes cannot be checked")
        return
    out.crcs_checked += 1
    if stored != actual:
        out.problems.append(
            f"{what}: CRC mismatch (stored {stored:#010x}, computed {actual:#010x})"
        )


def _chunk(out: Scan, data: bytes, start: int, c: Chunk) -> None:
    where = f"chunk at byte {start}"
    try:
        stream, length = get_chunk_data_stream(c)
        raw = stream.read(length)
    except Exception as exn:  # zstd/lz4 raise their own types on damaged data
        out.problems.append(f"{where}: does not decompress ({why(exn)}); its messages are lost")
        return
    before = len(out.problems)
    _crc(out, where, c.uncompressed_crc, zlib.crc32(raw))
    if len(out.problems) > before:
        out.problems[-1] += "; its messages are lost"
        return
    try:
        inner = breakup_chunk(c)
    except Exception as exn:  # records that do not parse inside a chunk whose CRC matches
        out.problems.append(
            f"{where}: its records do not parse ({why(exn)}); its messages are lost"
        )
        return
    n = 0
    for r in inner:
        if isinstance(r, Message):
            n += 1
            if not c.message_start_time <= r.log_time <= c.message_end_time:
                out.problems.append(
                    f"{where}: a message's log time {r.log_time} is outside the chunk's "
                    f"[{c.message_start_time}, {c.message_end_time}]"
                )
        if isinstance(r, CONTENT):
            out.records.append(Located(start, r))
    out.chunks.append(ChunkStat(start, c.compression, len(c.data), c.uncompressed_size, n))


def scan(path: str | Path) -> Scan:
    """Every readable content record of ``path`` and its CRC checks (module docstring); raises
    :class:`McapFileError` if nothing can be read."""
    p = Path(path)
    data = _read(p)
    out = Scan(p, len(data), readable_bytes=len(MAGIC))
    bio = io.BytesIO(data)
    records = _reader(bio, len(data), skip_magic=False)
    in_data, start, skipped = True, len(MAGIC), 0
    while True:
        start = max(bio.tell(), len(MAGIC))
        try:
            rec = next(records)
            bad = None
            if not isinstance(rec, Footer) and bio.tell() > _declared_end(data, start):
                bad = "its fields run past its declared length"  # it swallowed what follows
        except StopIteration:
            break
        except Exception as exn:  # mcap raises several types on cut or malformed records
            bad = why(exn)
        if bad is not None:
            op = data[start] if start < len(data) else -1
            if out.footer is not None:
                out.stop = "the footer is not followed by the closing magic"
            elif len(data) - start < RECORD_HEADER_BYTES:
                out.stop = f"the record header at byte {start} is cut off"
            else:
                length = int.from_bytes(data[start + 1 : start + RECORD_HEADER_BYTES], "little")
                have = len(data) - start - RECORD_HEADER_BYTES
                after = _declared_end(data, start)
                if length <= have and skipped < MAX_SKIPPED and _starts_record(data, after):
                    # its length is sound: the record is left out, the ones after it are read
                    skipped += 1
                    out.problems.append(
                        f"the {_name(op)} record at byte {start} ({length} B) does not parse: "
                        f"{bad}; it is left out"
                    )
                    bio.seek(after)
                    records = _reader(bio, len(data), skip_magic=True)
                    continue
                out.stop = (
                    f"the {_name(op)} record at byte {start} declares {length} bytes but only "
                    f"{have} are in the file (cut off)"
                    if length > have
                    else f"the {_name(op)} record at byte {start} does not parse: {bad}"
                )
            break
        end = bio.tell() if not isinstance(rec, Footer) else start + FOOTER_BYTES
        if not out.records and not isinstance(rec, Header):
            raise McapFileError(f"{p}: the first record is not the MCAP header; {GIVE}")
        if in_data and not isinstance(rec, DATA_SECTION):
            out.problems.append(
                f"{type(rec).__name__} record at byte {start}: a summary record in the data "
                "section (the record order is wrong)"
            )
        if isinstance(rec, Chunk):
            _chunk(out, data, start, rec)
        elif isinstance(rec, Attachment):
            stored = int.from_bytes(data[end - 4 : end], "little")
            actual = zlib.crc32(data[start + RECORD_HEADER_BYTES : end - 4])
            before = len(out.problems)
            _crc(out, f"attachment {excerpt(rec.name)} at byte {start}", stored, actual)
            if len(out.problems) > before:  # its bytes are not the ones written: never copied
                out.problems[-1] += "; it is left out"
                out.readable_bytes = end
                continue
        elif isinstance(rec, DataEnd):
            in_data, out.data_complete = False, True
            _crc(
                out,
                f"data section (DataEnd at byte {start})",
                rec.data_section_crc,
                zlib.crc32(data[:start]),
            )
        elif isinstance(rec, Footer):
            out.footer = rec
            begin = rec.summary_start or start
            actual = zlib.crc32(data[begin : end - 4])
            _crc(out, f"summary section (Footer at byte {start})", rec.summary_crc, actual)
            out.summary_sound = rec.summary_crc != 0 and rec.summary_crc == actual
        if in_data and isinstance(rec, CONTENT):
            out.records.append(Located(start, rec))
        elif not in_data and not isinstance(rec, DataEnd | Footer):
            out.summary.append(rec)
        out.readable_bytes = end
    if out.footer is not None and out.stop is None:
        out.complete = True
        out.readable_bytes = out.readable_bytes + len(MAGIC)
        if out.readable_bytes < len(data):
            out.problems.append(
                f"{len(data) - out.readable_bytes} trailing bytes after the closing magic "
                f"(from byte {out.readable_bytes}): another writer wrote over this file?"
            )
    elif out.stop is None:
        out.stop = "the file ends without a footer (the writer did not finish)"
    if in_data:
        out.notes.append("no DataEnd (the writer did not finish): the data-section CRC is unknown")
    if not out.records:
        raise McapFileError(f"{p}: no MCAP header could be read ({out.stop}); {GIVE}")
    return out


def create(path: str | Path, overwrite: bool = False) -> io.BufferedWriter:
    """Open ``path`` for writing, created exclusively: an existing file is an error
    (``FileExistsError``) unless ``overwrite``, and even then it is replaced only once this
    process has the new file (written beside it, renamed over it by :func:`commit`)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if not overwrite:
        return open(p, "xb")  # noqa: SIM115 - the caller closes it
    return open(p.with_name(f".{p.name}.{os.getpid()}.tmp"), "xb")  # noqa: SIM115


def commit(fh: io.BufferedWriter, path: str | Path) -> None:
    """Close ``fh`` (from :func:`create`); a replacement is renamed over ``path`` now."""
    fh.close()
    tmp = Path(fh.name) if isinstance(fh.name, str) else None
    if tmp is not None and tmp != Path(path) and tmp.name.endswith(".tmp"):
        os.replace(tmp, path)


def writer(fh: Any, chunk_size: int = CHUNK_BYTES) -> Writer:
    """The writer of every file commap writes: chunked, zstd, chunk and data CRCs, indexed."""
    return Writer(
        fh,
        chunk_size=chunk_size,
        compression=CompressionType.ZSTD,
        enable_crcs=True,
        enable_data_crcs=True,
    )


class RecordWriter:
    """A new MCAP file (chunked, zstd, CRCs, indexed) that content records are copied into.

    Schema and channel ids are renumbered as they are registered; messages refer to the ids of
    the source. The file is created exclusively (:func:`create`).
    """

    def __init__(self, path: str | Path, header: Header, overwrite: bool = False) -> None:
        self.path = Path(path)
        self._fh = create(self.path, overwrite)
        self.writer = writer(self._fh)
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

    def defines(self, rec: Schema | Channel) -> bool:
        """A schema or channel of the source with ``rec``'s id was copied already."""
        return rec.id in (self._schemas if isinstance(rec, Schema) else self._channels)

    def channel(self, topic: str, encoding: str, schema: int = 0) -> int:
        """Register a new channel (not from the source); returns its id in the new file."""
        return self.writer.register_channel(topic, encoding, schema)

    def finish(self) -> None:
        self.writer.finish()
        commit(self._fh, self.path)

    def abandon(self) -> None:
        """Close and delete the unfinished output (after an error: no half-written file)."""
        self._fh.close()
        Path(self._fh.name).unlink(missing_ok=True)


def summary_problems(sc: Scan) -> list[str]:
    """The summary section against the data section (only for a finished file)."""
    if not sc.complete:
        return []
    out: list[str] = []
    stats = [r for r in sc.summary if isinstance(r, McapStatistics)]
    msgs = [r.record for r in sc.records if isinstance(r.record, Message)]
    counts = {
        "message_count": len(msgs),
        "channel_count": len({r.id for r in sc.of(Channel)}),
        "attachment_count": len(sc.of(Attachment)),
        "metadata_count": len(sc.of(Metadata)),
        "chunk_count": len(sc.chunks),
    }
    if len(stats) != 1:
        out.append(f"the summary has {len(stats)} Statistics records, not 1")
    else:
        st = stats[0]
        for k, v in counts.items():
            if getattr(st, k) != v:
                out.append(f"summary Statistics: {k} is {getattr(st, k)}, the data section has {v}")
        if msgs and (st.message_start_time, st.message_end_time) != (
            min(m.log_time for m in msgs),
            max(m.log_time for m in msgs),
        ):
            out.append("summary Statistics: the message time range differs from the messages'")
    offsets = sorted(r.chunk_start_offset for r in sc.summary if isinstance(r, ChunkIndex))
    if offsets != [c.offset for c in sc.chunks]:
        out.append(
            f"summary chunk indexes point at {len(offsets)} offsets that are not the "
            f"{len(sc.chunks)} chunks' offsets"
        )
    n_att = sum(isinstance(r, AttachmentIndex) for r in sc.summary)
    if n_att != counts["attachment_count"]:
        out.append(
            f"the summary indexes {n_att} attachments, the file has {counts['attachment_count']}"
        )
    return out
