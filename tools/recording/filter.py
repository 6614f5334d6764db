"""``commap filter``: a copy of a recording with only some topics and ticks.

The copy is a recording like the live ones (chunked, zstd, CRCs, indexed; the metadata and the
true map kept) holding the messages that match ``--topics`` (keys or suffixes, shell patterns)
and belong to ticks ``A <= tick < B`` (``--ticks A:B``). With a tick range, the Hellos are kept
(every tool needs the run's config), and the End and the Reports only when the range reaches the
last tick. The writer's ``summary`` metadata is dropped when any message is, since it would no
longer describe the file. ``replay --verify`` accepts the output when whole ticks from 0 are kept
(fresh agents need every earlier tick); so do ``info`` and ``cat`` (they group the messages
by tick from tick 0), while ``cat --raw``, ``doctor`` and any MCAP reader read any selection.
Messages left out of the run (a stranger's, malformed or unexpected bytes) are copied as
recorded when they match, and ``commap filter`` names each one and exits 3, as the other
readers do (the copy is written all the same).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mcap.records import Message, Metadata

from .cat import matches
from .grouping import ticks
from .mcapio import RecordWriter
from .model import Recording, RecordingError


@dataclass(frozen=True, slots=True)
class TickRange:
    start: int
    stop: int | None  # None: to the end

    def __contains__(self, tick: object) -> bool:
        return (
            isinstance(tick, int) and self.start <= tick and (self.stop is None or tick < self.stop)
        )


def parse_ticks(text: str) -> TickRange:
    """``A:B``, ``A:`` or ``:B`` (B excluded), or ``T`` for one tick; raises ValueError."""
    a, sep, b = text.partition(":")
    try:
        start = int(a) if a.strip() else 0
        stop = (int(b) if b.strip() else None) if sep else start + 1
    except ValueError:
        raise ValueError(f"--ticks {text!r}: give A:B (ticks A to B-1), A:, :B or T") from None
    if start < 0 or (stop is not None and stop <= start):
        raise ValueError(f"--ticks {text!r}: give 0 <= A < B")
    return TickRange(start, stop)


@dataclass(frozen=True, slots=True)
class Filtered:
    path: Path
    kept: int
    dropped: int


def selected(rec: Recording, topics: list[str] | None, span: TickRange | None) -> set[int]:
    """The indexes of the messages of ``rec`` that the selection keeps (module docstring)."""
    run = ticks(rec) if span is not None else None
    last = len(run.ticks) if run is not None else 0
    keep = set()
    for m in rec.messages:
        if not matches(m.topic, m.suffix, topics):
            continue
        if run is not None and span is not None:
            t = run.tick_of.get(m.index)
            if t is None:
                whole_end = span.stop is None or span.stop >= last
                if not (m.suffix.startswith("hello/") or whole_end):
                    continue
            elif t not in span:
                continue
        keep.add(m.index)
    return keep


def filter_recording(
    rec: Recording,
    target: str | Path,
    topics: list[str] | None = None,
    span: TickRange | None = None,
    overwrite: bool = False,
) -> Filtered:
    """Write the selected messages of ``rec`` to ``target`` (module docstring)."""
    keep = selected(rec, topics, span)
    if not keep:
        raise RecordingError(f"{rec.path}: the selection keeps no message; widen --topics/--ticks")
    whole = len(keep) == len(rec.messages)
    w = RecordWriter(target, rec.scan.header, overwrite)
    try:
        i = 0
        for loc in rec.scan.records[1:]:
            r = loc.record
            if isinstance(r, Message):
                if i in keep:
                    w.copy(r)
                i += 1
            elif not (isinstance(r, Metadata) and r.name == "summary" and not whole):
                w.copy(r)
    except BaseException:
        w.abandon()
        raise
    w.finish()
    return Filtered(Path(target), len(keep), len(rec.messages) - len(keep))
