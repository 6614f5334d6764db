"""``commap filter``: a copy of a recording with only some topics, ticks or log times.

The copy is a recording like the live ones (chunked, zstd, CRCs, indexed; the metadata and the
true map kept) holding the messages that match ``--topics`` (keys or suffixes, shell patterns),
belong to ticks ``A <= tick < B`` (``--ticks A:B``) and were logged in ``[--start, --end)``
(:mod:`tools.recording.selection`). The Hellos are always kept, whatever the selection: they
carry the run's config, which every tool needs to read any message. The End and the Reports are
kept only when the tick range reaches the last tick. The writer's ``summary`` metadata is
dropped when any message is (it would no longer describe the file), and a ``filter`` metadata
record names the selection: ``source``, ``topics``, ``ticks``, ``start``, ``end``, ``kept``,
``dropped`` and ``whole`` — ``true`` when the copy is a whole run from tick 0 (every topic, no
later start), i.e. a run cut short, which every tool reads as the source (``replay --verify``
included). A copy that is not whole (``--topics path abstraction``, ``--ticks 5:10``) is a
*selection*: ``info`` shows its file, topics and selection (no accounting, which needs every
message from tick 0), ``cat`` decodes each message on its own (an Abstraction's θ; its levels
need the Seeker's knowledge of the earlier ticks), ``doctor``, ``list``, ``du`` and
``cat --raw`` read it as any file, and ``replay``, ``render`` and ``export`` say in one line that
they need the source (exit 1). Messages left out of the run (a stranger's, malformed or
unexpected bytes) are copied as recorded when they match, and ``commap filter`` names each one
and exits 3, as the other readers do (the copy is written all the same).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mcap.records import Message, Metadata

from .grouping import ticks
from .mcapio import RecordWriter
from .model import OptionError, Recording, RecordingError
from .selection import FILTER_METADATA, TickRange, TimeRange, matches

__all__ = ["EmptySelection", "Filtered", "filter_recording", "selected"]


class EmptySelection(RecordingError):
    """The selection keeps nothing (a usage error: the options, not the file, are wrong)."""


@dataclass(frozen=True, slots=True)
class Filtered:
    path: Path
    kept: int
    dropped: int
    whole: bool = True  # a whole run from tick 0 (module docstring), not a selection


def selected(
    rec: Recording,
    topics: list[str] | None,
    span: TickRange | None,
    times: TimeRange | None = None,
) -> set[int]:
    """The indexes of the messages of ``rec`` that the selection keeps (module docstring)."""
    if span is not None and rec.partial:  # a selection's ticks cannot be rebuilt
        raise OptionError(
            f"{rec.path} is {rec.selection_text()}: its ticks cannot be rebuilt, so --ticks "
            "does not apply; filter the source by ticks, or this copy by --topics/--start/--end"
        )
    run = ticks(rec) if span is not None else None
    last = len(run.ticks) if run is not None else 0
    keep = set()
    for m in rec.messages:
        if m.suffix.startswith("hello/"):
            keep.add(m.index)  # the run's config: every tool needs it
            continue
        if not matches(m.topic, m.suffix, topics):
            continue
        if times is not None and m.log_time not in times:
            continue
        if run is not None and span is not None:
            t = run.tick_of.get(m.index)
            if t is None:
                if not (span.stop is None or span.stop >= last):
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
    times: TimeRange | None = None,
) -> Filtered:
    """Write the selected messages of ``rec`` to ``target`` (module docstring); raises
    :class:`EmptySelection` when it keeps no message besides the Hellos."""
    keep = selected(rec, topics, span, times)
    if all(rec.messages[i].suffix.startswith("hello/") for i in keep):
        raise EmptySelection(
            f"{rec.path}: the selection keeps no message but the Hellos; widen "
            "--topics/--ticks/--start/--end"
        )
    everything = len(keep) == len(rec.messages)
    first = min((m.log_time for m in rec.messages), default=0)
    whole = not rec.partial and (
        everything
        or (
            all(matches(m.topic, m.suffix, topics) for m in rec.messages)
            and (span is None or span.start == 0)
            and (times is None or times.start is None or times.start <= first)
        )
    )
    meta = {
        "source": str(rec.path),
        "topics": " ".join(topics or ()),
        "ticks": str(span) if span is not None else "",
        "start": str(times.start) if times is not None and times.start is not None else "",
        "end": str(times.stop) if times is not None and times.stop is not None else "",
        "kept": str(len(keep)),
        "dropped": str(len(rec.messages) - len(keep)),
        "whole": "true" if whole else "false",
    }
    w = RecordWriter(target, rec.scan.header, overwrite)
    try:
        i = 0
        for loc in rec.scan.records[1:]:
            r = loc.record
            if isinstance(r, Message):
                if i in keep:
                    w.copy(r)
                i += 1
            elif isinstance(r, Metadata) and r.name == FILTER_METADATA and not everything:
                continue  # a copy of a copy: its own record below names the selection
            elif not (isinstance(r, Metadata) and r.name == "summary" and not everything):
                w.copy(r)
        if not everything:
            w.copy(Metadata(name=FILTER_METADATA, metadata=meta))
    except BaseException:
        w.abandon()
        raise
    w.finish()
    return Filtered(Path(target), len(keep), len(rec.messages) - len(keep), whole)
