"""``commap recover``: copy every readable record of a truncated MCAP file into a finished one.

A writer killed with SIGKILL leaves the records it had flushed, the last one possibly cut off,
and no summary or index. :func:`tools.recording.mcapio.scan` reads up to the last whole record; the
records are streamed in order into a new chunked, indexed file that any MCAP reader opens.
Works on any MCAP file, not only commap recordings.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mcap.records import Message

from .mcapio import McapFileError, RecordWriter, scan
from .model import RecordingError

EXIT_COMPLETE, EXIT_NOTHING_READ, EXIT_SOME_LOST = 0, 1, 3


@dataclass(frozen=True, slots=True)
class Recovery:
    source: Path
    target: Path
    messages: int  # messages copied
    records: int  # content records copied (header, schemas, channels, messages, ...)
    complete: bool  # the source was a finished file: nothing was lost
    stop: str | None  # where and why reading the source stopped
    readable_bytes: int
    source_bytes: int

    @property
    def exit_code(self) -> int:
        return EXIT_COMPLETE if self.complete else EXIT_SOME_LOST


def recover(source: str | Path, target: str | Path) -> Recovery:
    """Stream the readable records of ``source`` into ``target``; raises :class:`RecordingError`
    when nothing can be read (not MCAP, empty) or ``target`` is ``source``."""
    src, dst = Path(source), Path(target)
    if dst.exists() and src.exists() and dst.resolve() == src.resolve():
        raise RecordingError(f"{src}: recover writes a new file; give another path than the input")
    try:
        sc = scan(src)
    except McapFileError as exn:
        raise RecordingError(f"{exn}; nothing to recover") from None
    w = RecordWriter(dst, sc.header)
    try:
        for loc in sc.records[1:]:
            w.copy(loc.record)
    finally:
        w.finish()
    n_msgs = sum(isinstance(loc.record, Message) for loc in sc.records)
    stop = sc.stop
    if w.messages != n_msgs:  # messages of a channel no record defines cannot be attributed
        stop = f"{n_msgs - w.messages} messages name a channel no record defines; not copied"
    return Recovery(
        src,
        dst,
        w.messages,
        len(sc.records),
        sc.complete and w.messages == n_msgs,
        stop,
        sc.readable_bytes,
        sc.size,
    )
