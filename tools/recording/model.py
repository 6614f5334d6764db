"""A commap recording, opened and validated: its run, its messages, and the messages by tick.

:func:`open_recording` reads an MCAP file written by ``commap world`` (DESIGN.md §6) with
:func:`tools.recording.mcapio.scan`, so a truncated file (a killed writer) opens too, up to its
last whole record; a file whose CRCs fail does not (its bytes are not the ones recorded). It
checks what every tool relies on — the ``commap`` metadata, the protocol version, the Hello that
carries the run's :class:`~protocol.config.RunConfig`, the true map — and raises
:class:`RecordingError` with a one-line message naming the file, the record and the fix.

:func:`tools.recording.grouping.ticks` groups the messages of the lockstep by tick; what fits
nowhere is a :class:`Fault`, left out and reported.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from mcap.records import Attachment, Channel, Message, Metadata

from protocol import control
from protocol.config import RunConfig
from protocol.errors import DecodeError
from protocol.link import Received
from protocol.messages import Path as PathMsg

from .mcapio import McapFileError, Scan, excerpt, plain, scan
from .selection import FILTER_METADATA

PROFILE = "commap"
TRUTH = "truth.npy"
FloatArray = npt.NDArray[np.float64]
RE_RECORD = "re-record the run with `commap world --record FILE` (or `commap demo`)"


class RecordingError(Exception):
    """A file that the tools cannot use; the message names the file, the record and the fix."""


class OptionError(RecordingError):
    """An option that does not fit this recording (``--tick 999`` of a 50-tick run, a selection
    that keeps nothing, an output that exists): a usage error, exit 64 (``tools.cliutil``)."""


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


class FaultLog:
    """What the tools left out of a run, by message index (or (tick, key) for a message a tick
    lacks): a :class:`Recording`, or a live run's messages (``tools.recording.views.LiveRun``).
    Subclasses are dataclasses with ``run_id``, ``config`` and ``faults``."""

    run_id: str
    config: RunConfig
    faults: dict[int | tuple[int, str], Fault]

    def fault(self, m: Msg, tick: int | None, what: str) -> Fault:
        """Leave ``m`` out of the run and remember why (once: the command reports it)."""
        return self.faults.setdefault(m.index, Fault(m, tick, what))

    def gap(self, tick: int, key: str, what: str) -> Fault:
        """Remember that tick ``tick`` lacks its message on ``key``."""
        return self.faults.setdefault((tick, key), Fault(None, tick, what, key))

    def problems(self) -> list[Fault]:
        """Every fault met so far: the messages left out in file order, then the gaps."""
        msgs = sorted((k, f) for k, f in self.faults.items() if isinstance(k, int))
        gaps = sorted((k, f) for k, f in self.faults.items() if not isinstance(k, int))
        return [f for _, f in msgs] + [f for _, f in gaps]


@dataclass
class Recording(FaultLog):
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
    # what the tools left out, by message index (or (tick, key) for a message a tick lacks)
    faults: dict[int | tuple[int, str], Fault] = field(default_factory=dict)
    # a copy made by `commap filter`: its selection (tools.recording.selection.FILTER_METADATA)
    selection: dict[str, str] | None = None

    @property
    def partial(self) -> bool:
        """A filtered copy that is not a whole run from tick 0 (some topics, later ticks or
        later times only): its ticks cannot be rebuilt, so the tools that need them say so."""
        return self.selection is not None and self.selection.get("whole") != "true"

    def selection_text(self) -> str:
        s = self.selection or {}
        how = " ".join(f"--{k} {s[k]}" for k in ("topics", "ticks", "start", "end") if s.get(k))
        what = "a selection" if self.partial else "a copy"
        return f"{what} of {s.get('source', '?')} (commap filter {how})".replace(" )", ")")

    def require_whole(self, what: str) -> None:
        """Refuse a partial copy for a tool that needs every message from tick 0."""
        if self.partial:
            raise RecordingError(
                f"{self.path} is {self.selection_text()}: {what} needs every message of the run "
                "from tick 0; give it the source recording, or a copy made with `commap filter "
                "--ticks 0:B` (whole ticks from 0, every topic)"
            )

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
    seeker: control.Sense
    seeker_msg: Msg
    supporter: control.Sense | None = None
    supporter_msg: Msg | None = None
    path: Msg | None = None
    abstraction: Msg | None = None
    move: control.Move | None = None
    move_msg: Msg | None = None
    path_value: PathMsg | None = None  # the Path decoded
    received: Received | None = None  # the Abstraction decoded with the Seeker's knowledge
    fly: control.Fly | None = None  # the scout route: the Supporter's cell of the next tick
    fly_msg: Msg | None = None

    @property
    def msgs(self) -> list[Msg]:
        found = [self.seeker_msg, self.supporter_msg, self.path, self.abstraction, self.move_msg]
        found.append(self.fly_msg)
        return [m for m in found if m is not None]


def _metadata(sc: Scan, path: Path) -> tuple[dict[str, str], dict[str, str] | None]:
    meta = {m.name: dict(m.metadata) for m in sc.of(Metadata)}
    if "commap" not in meta and sc.header.profile == "commap":
        lost = " (left out by recover: it was damaged)" if "recovered" in meta else ""
        raise RecordingError(
            f"{path}: its 'commap' metadata record (run id, scenario) is missing{lost}: the "
            f"messages are still readable (`commap cat {path} --raw`), but no tool can interpret "
            "them without the run's scenario"
        )
    if "commap" not in meta:
        raise RecordingError(
            f"{path}: no 'commap' metadata record (profile {excerpt(sc.header.profile)}); this is not a "
            f"commap recording: {RE_RECORD}"
        )
    return meta["commap"], meta.get("summary")


def _check_version(meta: dict[str, str], path: Path) -> None:
    got = meta.get("protocol_version", "?")
    if got != str(control.PROTOCOL_VERSION):
        version = plain(meta.get("commap", "?"), 24)
        raise RecordingError(
            f"{path}: metadata 'commap' says protocol version {plain(got, 24)}, this commap "
            f"speaks {control.PROTOCOL_VERSION}; read it with the commap that wrote it "
            f"(version {version}: pip install commap=={version})"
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


def _config(msgs: list[Msg], path: Path, where: Any) -> tuple[RunConfig, dict[int, str]]:
    """The run's config from its Hellos, and the Hellos left out (by index: why), if another
    one decodes; refused when none does, or when two carry different configs."""
    configs, bad = [], {}
    for m in msgs:
        if m.suffix.startswith("hello/"):
            try:
                hello = control.decode(m.data)
            except DecodeError as exn:
                bad[m.index] = (m, f"the Hello does not decode: {exn}")
                continue
            if not isinstance(hello, control.Hello):
                bad[m.index] = (m, f"expected a Hello, got {hello}")
                continue
            configs.append(hello.config)
    if not configs and bad:
        m, what = next(iter(bad.values()))
        raise RecordingError(f"{where(m)}: {what}; {RE_RECORD}")
    if not configs and any(m.suffix for m in msgs):  # run messages, but no Hello among them
        raise RecordingError(
            f"{path}: no Hello recorded on commap/<run>/hello/<role>, though the file holds "
            f"{sum(1 for m in msgs if m.suffix)} messages of the run: a copy that dropped them (as "
            "`commap filter --topics` did before it kept the Hellos); filter the source again, "
            f"or read the bytes with `commap cat {path} --raw`"
        )
    if not configs:
        raise RecordingError(
            f"{path}: no Hello recorded on commap/<run>/hello/<role>: the run never started "
            f"(the robots did not join); {RE_RECORD}"
        )
    if any(c != configs[0] for c in configs[1:]):
        raise RecordingError(f"{path}: the robots were sent different configs; {RE_RECORD}")
    return configs[0], {i: what for i, (_, what) in bad.items()}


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

    cfg, bad_hellos = _config(msgs, p, where)
    if truth.shape != cfg.shape:
        raise RecordingError(
            f"{p}: the true map is {truth.shape[0]}x{truth.shape[1]} but the Hello says "
            f"{cfg.shape[0]}x{cfg.shape[1]}; {RE_RECORD}"
        )
    rec = Recording(p, sc, run_id, meta, scenario, summary, truth, cfg, msgs, channels)
    rec.selection = {m.name: dict(m.metadata) for m in sc.of(Metadata)}.get(FILTER_METADATA)
    for i, what in bad_hellos.items():
        rec.fault(msgs[i], None, what)
    return rec


@dataclass
class Run:
    """The messages grouped: ticks in order, and the run-level ones (End, Abort, Reports)."""

    ticks: list[Tick] = field(default_factory=list)
    end: control.End | None = None
    abort: control.Abort | None = None
    reports: dict[str, control.Report] = field(default_factory=dict)
    tick_of: dict[int, int] = field(default_factory=dict)  # message index -> tick
    faults: list[Fault] = field(default_factory=list)  # messages left out, ticks lacking one
    once: dict[str, Msg] = field(default_factory=dict)  # the End, Abort, Reports taken

    def helped(self, cfg: RunConfig, tick: int) -> bool:
        return cfg.mode != "u" and tick < cfg.t_max


@dataclass(frozen=True, slots=True)
class Fault:
    """A recorded message that is not part of the run (a stranger's bytes, a malformed or
    unexpected message: ``msg``), or a message a tick lacks (``msg`` None, ``key`` its key): the
    tools leave it out and report it (:mod:`tools.recording.grouping`)."""

    msg: Msg | None
    tick: int | None
    what: str
    missing_key: str = ""

    @property
    def key(self) -> str:
        return self.msg.topic if self.msg is not None else self.missing_key

    def __str__(self) -> str:
        at = f", tick {self.tick}" if self.tick is not None else ""
        if self.msg is None:
            return f"{self.key}{at}: {self.what}"
        return f"message #{self.msg.index} on {self.msg.topic}{at}: {self.what}"
