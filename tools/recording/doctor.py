"""``commap doctor``: is a recording whole? One line per problem (the ``mcap doctor`` habit).

MCAP level (:func:`tools.recording.mcapio.scan`): the structure (magic, header first, records
that parse, footer and closing magic, no trailing bytes, no summary record in the data section),
every CRC (each chunk's, each attachment's, the data section's, the summary's; a CRC left at 0
cannot be checked, which is a problem too), and the summary against the data: the Statistics
record's counts and time range, one chunk index per chunk at its offset, one attachment index
per attachment. commap level: the file opens as a recording, every tick is whole (it has its
Move, and while the Supporter flies its Sense, Path and Abstraction), the run has its End, and
the writer's summary metadata agrees with the figures recomputed from the bytes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Message, Metadata

from protocol.errors import ProtocolError

from .grouping import ticks
from .mcapio import McapFileError, scan, summary_problems
from .model import Recording, RecordingError, open_recording
from .selection import FILTER_METADATA


@dataclass
class Diagnosis:
    path: Path
    problems: list[str] = field(default_factory=list)
    messages: int = 0
    chunks: int = 0
    crcs_checked: int = 0
    partial: bool = False  # a filtered selection (not a whole run): its ticks are not checked

    @property
    def ok(self) -> bool:
        return not self.problems


def diagnose(path: str | Path) -> Diagnosis:
    """Every problem of ``path``, one line each (module docstring)."""
    d = Diagnosis(Path(path))
    try:
        sc = scan(path)
    except McapFileError as exn:
        d.problems.append(str(exn))
        return d
    d.messages = sum(isinstance(r.record, Message) for r in sc.records)
    d.chunks, d.crcs_checked = len(sc.chunks), sc.crcs_checked
    d.problems += sc.problems + sc.notes
    if not sc.complete:
        d.problems.append(f"not finished: {sc.stop}")
    d.problems += summary_problems(sc)
    if sc.damaged:  # on bytes that are not the recorded ones the run-level checks mean nothing
        d.problems.append("the commap-level checks were skipped: the file is damaged")
    else:
        sel = {m.name: m.metadata for m in sc.of(Metadata)}.get(FILTER_METADATA)
        d.partial = sel is not None and sel.get("whole") != "true"
        d.problems += commap_problems(sc.path)
    return d


def _team_problems(rec: Recording) -> list[str]:
    """A team's checks: an End or Abort, every robot reproduces its recorded bytes, the
    summary's per-link bits are the recorded ones (tools.recording.team)."""
    from .team import accounting, verify

    out = []
    kinds = {m.suffix for m in rec.messages}
    if "end" not in kinds and "abort" not in kinds:
        out.append(f"{rec.path}: no End or Abort recorded: the run did not finish")
    v = verify(rec)
    if v.divergence is not None:
        out.append(f"{rec.path}: a robot's bytes differ from its replay at {v.divergence}")
    agrees = accounting(rec).summary_agrees
    if agrees is False:
        out.append(f"{rec.path}: the writer's summary metadata differs from the recorded bytes")
    elif agrees is None:
        out.append(f"{rec.path}: no summary metadata (the writer did not finish the run)")
    return out


def commap_problems(path: Path) -> list[str]:
    """The commap-level checks; the lines name the record (see :class:`RecordingError`)."""
    from .info import info  # the agents' decoding: only once the file itself is sound

    try:
        rec = open_recording(path, allow_damaged=True)
        if rec.partial:  # a filtered selection: its ticks are not a run's, nothing to check
            return []
        if rec.config.team:
            return _team_problems(rec)
        run = ticks(rec)
        out = []
        last = run.ticks[-1] if run.ticks else None
        if last is not None and last.move is None:
            out.append(
                f"{rec.where(last.seeker_msg, last.tick)}: tick {last.tick} is not whole (no Move)"
            )
        out += [f"{path}: {f}" for f in rec.problems()]  # left out, or lacking
        if run.end is None and run.abort is None:
            out.append(f"{path}: no End or Abort recorded: the run did not finish")
        i = info(rec)
        if i.summary_agrees is False:
            out.append(f"{path}: the writer's summary metadata differs from the recorded bytes")
        elif i.summary_agrees is None:
            out.append(f"{path}: no summary metadata (the writer did not finish the run)")
        return out
    except (RecordingError, ProtocolError) as exn:
        return [str(exn)]
