"""``commap recover``: copy every readable record of an MCAP file into a new, finished one.

A writer killed with SIGKILL leaves the records it had flushed, the last one possibly cut off,
and no summary or index. :func:`tools.recording.mcapio.scan` reads them with ``mcap``'s stream
reader up to the last whole record; they are streamed in order into a new chunked, compressed,
indexed file (what live recordings are), which any MCAP reader opens. Works on any MCAP file.

Nothing was lost when every byte of the input was read as whole records and no CRC failed (a
file that only lacks its summary, as ``mcap recover`` counts it); records were lost when a record
was cut off or unreadable, or a chunk or an attachment failed its CRC.

A damaged record is never re-sealed: a chunk or an attachment whose CRC fails is left out (the
output would otherwise carry the damaged bytes under a fresh, valid CRC, and every tool would
call them whole), and the output says what is missing. Records that have no CRC of their own
(the header, metadata) are only covered by the data section's CRC; when that one fails, which of
them changed cannot be told, so they are copied and the output carries a ``recovered`` metadata
record naming every failed check, which ``commap doctor`` reports: a file recovered from a
damaged one is never called whole.

A channel's record lost with a damaged chunk would orphan every later message of that channel;
MCAP writers repeat the schema and channel records in the summary section, so when that
section's CRC matches, the definition is taken from there and the messages are kept (the output
line counts the definitions restored).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mcap.records import Channel, Message, Metadata, Schema

from .mcapio import McapFileError, RecordWriter, Scan, scan
from .model import RecordingError

EXIT_COMPLETE, EXIT_NOTHING_READ, EXIT_SOME_LOST = 0, 1, 3
RECOVERED = "recovered"  # the metadata record naming what was damaged in the source
MAX_NOTE = 4096  # characters of that note


def recovered_note(src: Path, problems: list[str]) -> dict[str, str]:
    return {"source": src.name, "damaged": "; ".join(problems)[:MAX_NOTE]}


@dataclass(frozen=True, slots=True)
class Recovery:
    source: Path
    target: Path
    messages: int  # messages copied
    records: int  # content records copied (header, schemas, channels, messages, ...)
    finished: bool  # the source had its footer (it was a finished file)
    lost: list[str]  # what could not be copied, one line each (empty: nothing lost)
    readable_bytes: int
    source_bytes: int
    restored: int = 0  # schema and channel records taken from the source's summary section

    @property
    def complete(self) -> bool:
        return not self.lost

    @property
    def exit_code(self) -> int:
        return EXIT_COMPLETE if self.complete else EXIT_SOME_LOST


def recover(source: str | Path, target: str | Path, overwrite: bool = False) -> Recovery:
    """Stream the readable records of ``source`` into ``target``; raises :class:`RecordingError`
    when nothing can be read (not MCAP, empty) or ``target`` is ``source``."""
    src, dst = Path(source), Path(target)
    if dst.exists() and src.exists() and dst.resolve() == src.resolve():
        raise RecordingError(f"{src}: recover writes a new file; give another path than the input")
    try:
        sc = scan(src)
    except McapFileError as exn:
        raise RecordingError(f"{exn}; nothing to recover") from None
    w = RecordWriter(dst, sc.header, overwrite)
    spare = _spare_definitions(sc)
    restored = 0
    try:
        for loc in sc.records[1:]:
            rec = loc.record
            if isinstance(rec, Metadata) and rec.name == RECOVERED:
                continue  # a file recovered before: its note is rewritten below
            if isinstance(rec, Message):
                # a channel whose record was in a damaged chunk: the summary's copy names it
                for d in spare.get(rec.channel_id, ()):
                    if not w.defines(d):
                        w.copy(d)
                        restored += 1
            w.copy(rec)
        if sc.problems:  # what was damaged in the source, in the output itself
            w.copy(Metadata(RECOVERED, recovered_note(src, sc.problems)))
    except BaseException:
        w.abandon()
        raise
    w.finish()
    lost = list(sc.problems)
    if sc.cut and not sc.data_complete:  # a cut in the summary loses no content
        lost.append(f"reading stopped: {sc.stop} ({sc.size - sc.readable_bytes} B not read)")
    n_msgs = sum(isinstance(loc.record, Message) for loc in sc.records)
    if w.messages != n_msgs:  # messages of a channel no record defines cannot be attributed
        lost.append(f"{n_msgs - w.messages} messages name a channel no record defines")
    return Recovery(
        src,
        dst,
        w.messages,
        len(sc.records) + restored,
        sc.complete,
        lost,
        sc.readable_bytes,
        sc.size,
        restored,
    )


def _spare_definitions(sc: Scan) -> dict[int, tuple[Schema | Channel, ...]]:
    """Channel id -> the records that define it (its schema, if any, then the channel) in the
    summary section, which MCAP writers repeat there; only when that section's CRC matches, so
    a definition lost with a damaged chunk is restored from bytes that are sound."""
    if not sc.summary_sound:
        return {}
    schemas = {r.id: r for r in sc.summary if isinstance(r, Schema)}
    return {
        c.id: ((schemas[c.schema_id], c) if c.schema_id in schemas else (c,))
        for c in sc.summary
        if isinstance(c, Channel) and (c.schema_id == 0 or c.schema_id in schemas)
    }
