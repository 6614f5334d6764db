"""What ``cat`` and ``filter`` select: topics, ticks, log times, a count; parsed as options.

Light on purpose (no mcap, no numpy): the parsers are argparse ``type=`` functions, so a bad
``--ticks 5:x`` or ``--start yesterday`` is a usage error (exit 64) before any file is read.

- ``--ticks A:B`` (ticks A to B-1; ``A:``, ``:B``, or ``T`` for one tick);
- ``--start`` / ``--end`` (the ``mcap`` CLI's names): log times, ``start <= log_time < end``,
  each as nanoseconds since the epoch (what ``cat`` prints as ``log_time``), an RFC 3339 date
  (what ``info`` prints: ``2026-12-22T00:22:12.040+00:00``; without a zone, UTC), or ``+S``:
  S seconds after the recording's first message (``--start +2.5 --end +10``).

A filtered copy (``commap filter``) carries a ``filter`` metadata record naming its selection
(:data:`FILTER_METADATA`), so the tools read it as the part of a run it is.
"""

from __future__ import annotations

import argparse
import fnmatch
from dataclasses import dataclass
from datetime import UTC, datetime

FILTER_METADATA = "filter"  # the metadata record a filtered copy carries (its selection)


@dataclass(frozen=True, slots=True)
class TickRange:
    start: int
    stop: int | None  # None: to the end

    def __contains__(self, tick: object) -> bool:
        return (
            isinstance(tick, int) and self.start <= tick and (self.stop is None or tick < self.stop)
        )

    def __str__(self) -> str:
        if self.stop == self.start + 1:
            return str(self.start)
        return f"{self.start}:{'' if self.stop is None else self.stop}"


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


def ticks_arg(text: str) -> TickRange:
    """``--ticks`` as an argparse type (a bad value is a usage error)."""
    try:
        return parse_ticks(text)
    except ValueError as exn:
        raise argparse.ArgumentTypeError(str(exn).removeprefix(f"--ticks {text!r}: ")) from None


@dataclass(frozen=True, slots=True)
class TimeBound:
    """A log time: absolute (ns since the epoch), or ``relative`` ns after the first message."""

    ns: int
    relative: bool = False
    text: str = ""

    def at(self, first_ns: int) -> int:
        return first_ns + self.ns if self.relative else self.ns


def time_arg(text: str) -> TimeBound:
    """``--start`` / ``--end``: nanoseconds, an RFC 3339 date, or ``+S`` seconds after the
    first message (module docstring); an argparse type."""
    t = text.strip()
    try:
        if t.startswith("+"):
            s = float(t[1:])
            if not s >= 0 or s == float("inf"):
                raise ValueError
            return TimeBound(round(s * 1e9), True, text)
        if t.isdigit():
            return TimeBound(int(t), False, text)
        d = datetime.fromisoformat(t.replace("Z", "+00:00"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a log time: give nanoseconds (as `commap cat` prints log_time), an "
            "RFC 3339 date (2026-12-22T00:22:12.040+00:00, as `commap info` prints) or +SECONDS "
            "after the first message"
        ) from None
    if d.tzinfo is None:
        d = d.replace(tzinfo=UTC)
    delta = d - datetime(1970, 1, 1, tzinfo=UTC)
    ns = (delta.days * 86_400 + delta.seconds) * 1_000_000_000 + delta.microseconds * 1000
    if ns < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is before 1970")
    return TimeBound(ns, False, text)


@dataclass(frozen=True, slots=True)
class TimeRange:
    """``start <= log_time < end`` (None: unbounded), resolved against the first message."""

    start: int | None
    stop: int | None

    def __contains__(self, ns: object) -> bool:
        return (
            isinstance(ns, int)
            and (self.start is None or ns >= self.start)
            and (self.stop is None or ns < self.stop)
        )


def time_range(start: TimeBound | None, end: TimeBound | None, first_ns: int) -> TimeRange | None:
    if start is None and end is None:
        return None
    return TimeRange(
        start.at(first_ns) if start is not None else None,
        end.at(first_ns) if end is not None else None,
    )


def matches(topic: str, suffix: str, patterns: list[str] | None) -> bool:
    """A topic is selected by its key or its suffix under ``commap/<run>/`` (shell patterns)."""
    if not patterns:
        return True
    return any(fnmatch.fnmatchcase(topic, p) or fnmatch.fnmatchcase(suffix, p) for p in patterns)
