"""A commap recording, opened and validated: its run, its messages, and the messages by tick.

:func:`open_recording` reads an MCAP file written by ``commap world`` (DESIGN.md §6) with
:func:`tools.recording.mcapio.scan`, so a truncated file (a killed writer) opens too, up to its
last whole record; a file whose CRCs fail does not (its bytes are not the ones recorded). It
checks what every tool relies on — the ``commap`` metadata, the protocol version, the Hello that
carries the run's :class:`~protocol.config.RunConfig`, the true map — and raises
:class:`RecordingError` with a one-line message naming the file, the record and the fix.

:func:`ticks` groups the messages of the lockstep by tick (Sense and Move carry their tick; the
k-th Path and the k-th Abstraction are tick k, as the Supporter's node reads them).
"""

from __future__ import annotations

import io
import json
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from mcap.records import Attachment, Channel, Message, Metadata

from protocol import sim
from protocol.config import RunConfig
from protocol.errors import DecodeError

from .mcapio import McapFileError, Scan, scan

PROFILE = "commap"
TRUTH = "truth.npy"
FloatArray = npt.NDArray[np.float64]
RE_RECORD = "re-record the run with `commap world --record FILE` (or `commap demo`)"


class RecordingError(Exception):
    """A file that the tools cannot use; the message names the file, the record and the fix."""


@dataclass(frozen=True, slots=True)
class Msg:
    """One recorded message: its index in the file, key, suffix under ``commap/<run>/``."""

    index: int
    topic: str
    suffix: str
    encoding: str
    log_time: int
    data: bytes
    offset: int  # byte offset of its record


@dataclass
class Recording:
    path: Path
    scan: Scan
    run_id: str
    meta: dict[str, str]
    scenario: dict[str, Any]
    summary: dict[str, str] | None  # the writer's summary metadata (absent if it was killed)
    truth: FloatArray
    config: RunConfig
    messages: list[Msg]
    channels: dict[int, Channel]
    faults: dict[int, Fault] = field(
        default_factory=dict
    )  # by message index, as the tools meet them

    def fault(self, m: Msg, tick: int | None, what: str) -> Fault:
        """Leave ``m`` out of the run and remember why (the command reports it)."""
        f = self.faults.setdefault(m.index, Fault(m, tick, what))
        return f

    @property
    def complete(self) -> bool:
        return self.scan.complete

    def where(self, m: Msg, tick: int | None = None) -> str:
        at = f", tick {tick}" if tick is not None else ""
        return f"{self.path}: message #{m.index} on {m.topic}{at} (record at byte {m.offset})"

    def bad_bytes(self, m: Msg, exn: Exception, tick: int | None = None) -> RecordingError:
        return RecordingError(
            f"{self.where(m, tick)}: undecodable bytes: {exn}; the recording is damaged there: "
            f"{RE_RECORD}, or read the raw bytes with `commap cat {self.path} --raw`"
        )


@dataclass
class Tick:
    """The lockstep messages of one tick (None where the recording has none)."""

    tick: int
    seeker: sim.Sense
    seeker_msg: Msg
    supporter: sim.Sense | None = None
    supporter_msg: Msg | None = None
    path: Msg | None = None
    abstraction: Msg | None = None
    move: sim.Move | None = None
    move_msg: Msg | None = None

    @property
    def msgs(self) -> list[Msg]:
        found = [self.seeker_msg, self.supporter_msg, self.path, self.abstraction, self.move_msg]
        return [m for m in found if m is not None]


def _metadata(sc: Scan, path: Path) -> tuple[dict[str, str], dict[str, str] | None]:
    meta = {m.name: dict(m.metadata) for m in sc.of(Metadata)}
    if "commap" not in meta:
        raise RecordingError(
            f"{path}: no 'commap' metadata record (profile {sc.header.profile!r}); this is not a "
            f"commap recording: {RE_RECORD}"
        )
    return meta["commap"], meta.get("summary")


def _check_version(meta: dict[str, str], path: Path) -> None:
    got = meta.get("protocol_version", "?")
    if got != str(sim.PROTOCOL_VERSION):
        raise RecordingError(
            f"{path}: metadata 'commap' says protocol version {got}, this commap speaks "
            f"{sim.PROTOCOL_VERSION}; read it with the commap that wrote it "
            f"(version {meta.get('commap', '?')}: pip install commap=={meta.get('commap', '?')})"
        )


def _truth(sc: Scan, path: Path) -> FloatArray:
    for a in sc.of(Attachment):
        if a.name == TRUTH:
            try:
                x = np.load(io.BytesIO(a.data), allow_pickle=False)
            except (ValueError, OSError, EOFError) as exn:
                raise RecordingError(
                    f"{path}: attachment {TRUTH} is not a .npy array ({exn}); {RE_RECORD}"
                ) from None
            if x.ndim != 2 or not np.issubdtype(x.dtype, np.floating):
                raise RecordingError(
                    f"{path}: attachment {TRUTH} holds a {x.dtype} array of shape {x.shape}, "
                    f"not a 2-D float map; {RE_RECORD}"
                )
            return np.asarray(x, dtype=np.float64)
    raise RecordingError(f"{path}: no attachment {TRUTH} (the true map); {RE_RECORD}")


def messages_of(sc: Scan, path: Path, run_id: str) -> tuple[list[Msg], dict[int, Channel]]:
    """The messages of a scanned file with their channels' topics (suffix under the run)."""
    channels: dict[int, Channel] = {}
    out: list[Msg] = []
    prefix = f"commap/{run_id}/"
    for loc in sc.records:
        r = loc.record
        if isinstance(r, Channel):
            channels[r.id] = r
        elif isinstance(r, Message):
            ch = channels.get(r.channel_id)
            if ch is None:
                raise RecordingError(
                    f"{path}: message #{len(out)} (record at byte {loc.offset}) names channel "
                    f"{r.channel_id}, which no channel record defines; {RE_RECORD}"
                )
            suffix = ch.topic[len(prefix) :] if ch.topic.startswith(prefix) else ""
            out.append(
                Msg(len(out), ch.topic, suffix, ch.message_encoding, r.log_time, r.data, loc.offset)
            )
    return out, channels


def _config(msgs: list[Msg], path: Path, where: Any) -> RunConfig:
    configs = []
    for m in msgs:
        if m.suffix.startswith("hello/"):
            try:
                hello = sim.decode(m.data)
            except DecodeError as exn:
                raise RecordingError(
                    f"{where(m)}: the Hello does not decode: {exn}; {RE_RECORD}"
                ) from None
            if not isinstance(hello, sim.Hello):
                raise RecordingError(f"{where(m)}: expected a Hello, got {hello}; {RE_RECORD}")
            configs.append(hello.config)
    if not configs:
        raise RecordingError(
            f"{path}: no Hello recorded on commap/<run>/hello/<role>: the run never started "
            f"(the robots did not join); {RE_RECORD}"
        )
    if any(c != configs[0] for c in configs[1:]):
        raise RecordingError(f"{path}: the robots were sent different configs; {RE_RECORD}")
    return configs[0]


def damaged(sc: Scan) -> RecordingError:
    more = f" (and {len(sc.problems) - 1} more)" if len(sc.problems) > 1 else ""
    return RecordingError(
        f"{sc.path}: damaged: {sc.problems[0]}{more}; its figures cannot be trusted: see "
        f"`commap doctor {sc.path}`; `commap recover` keeps what is intact"
    )


def open_recording(path: str | Path, allow_damaged: bool = False) -> Recording:
    """Open and validate a commap recording; raises :class:`RecordingError`, also when a CRC
    fails (unless ``allow_damaged``: ``commap doctor`` reads on to name every problem)."""
    p = Path(path)
    try:
        sc = scan(p)
    except McapFileError as exn:
        raise RecordingError(str(exn)) from None
    if sc.damaged and not allow_damaged:
        raise damaged(sc)
    meta, summary = _metadata(sc, p)
    _check_version(meta, p)
    run_id = meta.get("run_id", "")
    try:
        scenario = json.loads(meta.get("scenario", "{}"))
    except json.JSONDecodeError as exn:
        raise RecordingError(
            f"{p}: metadata 'commap' scenario is not JSON ({exn}); {RE_RECORD}"
        ) from None
    truth = _truth(sc, p)
    msgs, channels = messages_of(sc, p, run_id)

    def where(m: Msg) -> str:
        return f"{p}: message #{m.index} on {m.topic} (record at byte {m.offset})"

    cfg = _config(msgs, p, where)
    if truth.shape != cfg.shape:
        raise RecordingError(
            f"{p}: the true map is {truth.shape[0]}x{truth.shape[1]} but the Hello says "
            f"{cfg.shape[0]}x{cfg.shape[1]}; {RE_RECORD}"
        )
    return Recording(p, sc, run_id, meta, scenario, summary, truth, cfg, msgs, channels)


@dataclass
class Run:
    """The messages grouped: ticks in order, and the run-level ones (End, Abort, Reports)."""

    ticks: list[Tick] = field(default_factory=list)
    end: sim.End | None = None
    abort: sim.Abort | None = None
    reports: dict[str, sim.Report] = field(default_factory=dict)
    tick_of: dict[int, int] = field(default_factory=dict)  # message index -> tick
    faults: list[Fault] = field(default_factory=list)  # messages left out, and why

    def helped(self, cfg: RunConfig, tick: int) -> bool:
        return cfg.mode != "u" and tick < cfg.t_max


@dataclass(frozen=True, slots=True)
class Fault:
    """A recorded message that is not part of the run (a stranger's bytes, a malformed or
    unexpected message): the tools leave it out of the ticks and report it."""

    msg: Msg
    tick: int | None
    what: str

    def __str__(self) -> str:
        at = f", tick {self.tick}" if self.tick is not None else ""
        return f"message #{self.msg.index} on {self.msg.topic}{at}: {self.what}"


def _what(message: str) -> str:
    """What was wrong, out of a RecordingError's message (between the place and the fix)."""
    m = re.search(r"\(record at byte \d+\): (.*?)(; |$)", message)
    return m.group(1) if m else message


def _sim(rec: Recording, m: Msg, tick: int | None = None, sense_window: int | None = None) -> Any:
    try:
        if sense_window is None:
            return sim.decode(m.data)
        return sim.decode(m.data, shape=rec.config.shape, window=sense_window)
    except DecodeError as exn:
        raise rec.bad_bytes(m, exn, tick) from None


def ticks(rec: Recording) -> Run:
    """Group the lockstep messages by tick; raises :class:`RecordingError` on a broken sequence."""
    run = Run()
    counts = {"path": 0, "abstraction": 0}
    ahead: dict[int, tuple[Any, Msg]] = {}  # Supporter Senses recorded before their tick began

    def tick_for(m: Msg, t: int) -> Tick:
        if not 0 <= t < len(run.ticks):
            raise RecordingError(
                f"{rec.where(m, t)}: no Sense of tick {t} precedes it; the messages are out of "
                f"order, {RE_RECORD}"
            )
        run.tick_of[m.index] = t
        return run.ticks[t]

    for m in rec.messages:
        try:
            _group(rec, run, m, tick_for, ahead, counts)
        except RecordingError as exn:  # left out and reported: the rest of the run stays readable
            at = run.ticks[-1].tick if run.ticks else None
            run.faults.append(rec.fault(m, at, _what(str(exn))))
    if ahead and run.end is not None:  # a run cut short may hold one; a finished run never
        early_m = next(iter(ahead.values()))[1]
        raise RecordingError(
            f"{rec.where(early_m)}: a Supporter Sense of tick {min(ahead)}, which never began; "
            f"{RE_RECORD}"
        )
    _check_ticks(rec, run)
    return run


def _group(
    rec: Recording,
    run: Run,
    m: Msg,
    tick_for: Callable[[Msg, int], Tick],
    ahead: dict[int, tuple[Any, Msg]],
    counts: dict[str, int],
) -> None:
    """Put one message into its tick; RecordingError if it fits nowhere (then it is a Fault)."""
    cfg = rec.config
    s = m.suffix
    if s == "sense/seeker":
        msg = _sim(rec, m, len(run.ticks), cfg.seeker_window)
        if not isinstance(msg, sim.Sense) or msg.tick != len(run.ticks):
            raise RecordingError(
                f"{rec.where(m)}: expected the Sense of tick {len(run.ticks)}, got {msg}; "
                f"{RE_RECORD}"
            )
        run.tick_of[m.index] = msg.tick
        run.ticks.append(Tick(msg.tick, msg, m))
        if msg.tick in ahead:
            early, early_m = ahead.pop(msg.tick)
            run.tick_of[early_m.index] = msg.tick
            run.ticks[-1].supporter, run.ticks[-1].supporter_msg = early, early_m
    elif s == "sense/supporter":
        msg = _sim(rec, m, None, cfg.supporter_window)
        at = msg.tick if isinstance(msg, sim.Sense) else -1
        if at == len(run.ticks) and at not in ahead:
            ahead[at] = (msg, m)  # sent ahead of its tick (world.node._sense_ahead)
            return
        t = tick_for(m, at)
        t.supporter, t.supporter_msg = msg, m
    elif s == "path":
        tick_for(m, counts["path"]).path = m
        counts["path"] += 1
    elif s == "abstraction":
        tick_for(m, counts["abstraction"]).abstraction = m
        counts["abstraction"] += 1
    elif s == "move":
        msg = _sim(rec, m)
        t = tick_for(m, msg.tick if isinstance(msg, sim.Move) else -1)
        t.move, t.move_msg = msg, m
    elif s in ("end", "abort") or s.startswith("report/"):
        msg = _sim(rec, m)
        if isinstance(msg, sim.End):
            run.end = msg
        elif isinstance(msg, sim.Abort):
            run.abort = msg
        elif isinstance(msg, sim.Report):
            run.reports[msg.role] = msg


def _check_ticks(rec: Recording, run: Run) -> None:
    """Every tick but a truncated last one has its Move, and its Path and Abstraction if helped."""
    for t in run.ticks:
        last = t is run.ticks[-1]
        if t.move is None and not last:
            raise RecordingError(
                f"{rec.where(t.seeker_msg)}: tick {t.tick} has no Move; {RE_RECORD}"
            )
        helped = run.helped(rec.config, t.tick)
        missing = [
            what
            for what, m in (
                ("Sense", t.supporter_msg),
                ("Path", t.path),
                ("Abstraction", t.abstraction),
            )
            if helped and m is None
        ]
        if missing and t.move is not None:
            raise RecordingError(
                f"{rec.where(t.move_msg or t.seeker_msg)}: tick {t.tick} has a Move but no Supporter "
                f"{', '.join(missing)}; {RE_RECORD}"
            )
        extra = [m for m in (t.supporter_msg, t.path, t.abstraction) if m is not None]
        if extra and not helped:
            raise RecordingError(
                f"{rec.where(extra[0], t.tick)}: the Supporter's route ended at tick "
                f"{rec.config.t_max}, yet this tick has its messages; {RE_RECORD}"
            )
