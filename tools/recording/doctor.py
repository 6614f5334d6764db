"""``commap doctor``: is a recording whole? One line per problem (the ``mcap doctor`` habit).

MCAP level (:func:`tools.recording.mcapio.scan`): the structure (magic, header first, records
that parse, footer and closing magic, no trailing bytes, no summary record in the data section),
every CRC (each chunk's, each attachment's, the data section's, the summary's; a CRC left at 0
cannot be checked, which is a problem too), and the summary against the data: the Statistics
record's counts and time range, one chunk index per chunk at its offset, one attachment index
per attachment. commap level: the file opens as a recording, every tick is whole (it has its
Move, and while the Supporter flies its Sense, Path and Abstraction), the run has its End, and
nothing in the recording contradicts the rest of it (:mod:`tools.recording.evidence`: every
sensed window against the attached true map, the End against the recorded Moves, the bits
against the payloads, the summary metadata key by key, the Reports' counters against the
recorded traffic), each disagreement named by message, tick and field.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Message, Metadata

from protocol.errors import ProtocolError

from .grouping import ticks
from .mcapio import McapFileError, scan, summary_problems
from .model import Recording, RecordingError, open_recording
from .recover import RECOVERED
from .selection import FILTER_METADATA


@dataclass
class Diagnosis:
    path: Path
    problems: list[str] = field(default_factory=list)
    messages: int = 0
    chunks: int = 0
    crcs_checked: int = 0
    aborted: str | None = None  # "tick N: reason" of a run an Abort ended (a whole file)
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
    if not sc.complete and sc.data_complete:  # the DataEnd was read: only the summary is hurt
        whole = (
            f"; the data section is whole (`commap recover {sc.path} OUT` rebuilds the summary)"
            if not sc.problems
            else ""
        )
        d.problems.append(f"the summary section is damaged: {sc.stop}{whole}")
    elif not sc.complete:
        d.problems.append(f"not finished: {sc.stop}")
    d.problems += summary_problems(sc)
    for m in sc.of(Metadata):
        if m.name == RECOVERED:
            damaged = dict(m.metadata).get("damaged", "?")
            d.problems.append(
                f"recovered from a damaged file ({dict(m.metadata).get('source', '?')[:80]}): "
                f"what failed its check there was left out or cannot be vouched for: "
                f"{damaged[:400]}{'...' if len(damaged) > 400 else ''}"
            )
    if sc.damaged:  # on bytes that are not the recorded ones the run-level checks mean nothing
        d.problems.append("the commap-level checks were skipped: the file is damaged")
    else:
        sel = {m.name: m.metadata for m in sc.of(Metadata)}.get(FILTER_METADATA)
        d.partial = sel is not None and sel.get("whole") != "true"
        d.problems += commap_problems(sc.path, d)
    return d


MAX_LINES = 12  # lines of one kind of check: a hole of 50 ticks is one cause, not 100 lines


def _capped(path: Path, lines: list[str]) -> list[str]:
    """The first :data:`MAX_LINES` of ``lines``, then one line counting the rest."""
    if len(lines) <= MAX_LINES:
        return lines
    return [
        *lines[:MAX_LINES],
        f"{path}: ... and {len(lines) - MAX_LINES} more like these (`commap cat {path}` lists "
        "every message)",
    ]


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


def commap_problems(path: Path, into: Diagnosis | None = None) -> list[str]:
    """The commap-level checks; the lines name the record (see :class:`RecordingError`).

    A run an Abort ended (a robot or the world stopped by a signal, a peer lost) is a whole
    recording when the writer finished the file: its last tick may lack its Move (the abort
    came in the middle of it) and it has no summary metadata (it has no result); ``into``
    gets the tick and the reason (:attr:`Diagnosis.aborted`)."""
    from .evidence import contradictions  # the agents' decoding: once the file is sound

    try:
        rec = open_recording(path, allow_damaged=True)
        if rec.partial:  # a filtered selection: its ticks are not a run's, nothing to check
            return []
        if rec.config.team:
            return _team_problems(rec)
        run = ticks(rec)
        out = []
        last = run.ticks[-1] if run.ticks else None
        aborted = run.abort is not None and run.end is None
        if aborted and into is not None and run.abort is not None:
            into.aborted = f"tick {last.tick if last else 0}: {run.abort.reason}"
        whole = [t for t in run.ticks[:-1] if t.move is None] + (
            [last] if last is not None and last.move is None and not aborted else []
        )
        for t in whole[:1]:
            out.append(f"{rec.where(t.seeker_msg, t.tick)}: tick {t.tick} is not whole (no Move)")
        out += _capped(path, [f"{path}: {f}" for f in rec.problems()])  # left out, or lacking
        if run.end is None and run.abort is None:
            out.append(f"{path}: no End or Abort recorded: the run did not finish")
        out += _capped(path, [str(c) for c in contradictions(rec, run)])
        if rec.summary is None and not aborted:
            out.append(f"{path}: no summary metadata (the writer did not finish the run)")
        return out
    except (RecordingError, ProtocolError) as exn:
        return [str(exn)]
