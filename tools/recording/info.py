"""``commap info``: what a recording holds and its bit accounting, recomputed from the bytes.

Nothing is copied from the writer's ``summary`` metadata or the End message: the trail comes from
the recorded Moves, the cost from the recorded true map (eq. ``acc_cost``), θ and ``n_θ`` from the
recorded Abstractions decoded by the normative side (:class:`protocol.link.SeekerModel`), path
bits from the recorded Paths, FI's bits from the trail (:func:`world.episode.fi_equivalent_bits`),
TCP bytes from the robots' recorded Reports. The figures are those ``commap demo`` prints; the
summary metadata is only compared with them (``summary_agrees``).

A filtered copy that is not a whole run (``Recording.partial``: some topics, or ticks from A > 0)
has no accounting (it needs every message from tick 0): its Info holds the file, the topics and
the selection, ``partial`` is true, and ``--json`` leaves the accounting keys out rather than
print zeros as if they were figures.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from typing import Any

from mcap.records import Attachment, Metadata

from protocol.grid import MOVE_NAMES, MOVES, cell_cost
from protocol.link import Received
from protocol.messages import Path, path_bits
from world.episode import fi_equivalent_bits

from ..summary import ZENOH_FRAMING_BYTES, framing_messages
from .grouping import describe, supporter_cells, ticks
from .mcapio import summary_problems
from .model import RE_RECORD, Recording, RecordingError, Run, Tick

Cell = tuple[int, int]
SENDS = {  # which topics each process publishes
    "world": ("hello/", "sense/", "end"),
    "seeker": ("path", "move", "report/seeker"),
    "supporter": ("abstraction", "fly", "report/supporter"),
}


@dataclass(frozen=True, slots=True)
class LinkTick:
    """One tick decoded: where the Seeker was, its Path, the Abstraction (θ, n_θ, blocks)."""

    tick: int
    pos: Cell
    path: Path | None
    path_bits: int
    received: Received | None


@dataclass
class Decoded:
    """The run replayed at the world's level: trail, cost and every link message decoded."""

    trail: list[Cell]
    cost: float
    reached: bool
    steps: int
    link: list[LinkTick]


def decode_run(rec: Recording, run: Run) -> Decoded:
    """Walk the recorded ticks as the world's lockstep loop does, with the link messages the
    grouping decoded (:mod:`tools.recording.grouping`: what did not decode is left out)."""
    cfg = rec.config
    true_cost = cell_cost(rec.truth, cfg.a, cfg.epsilon)
    pos, trail, cost, link, steps = cfg.seeker_start, [cfg.seeker_start], 0.0, [], 0
    for i, t in enumerate(run.ticks):
        if t.seeker.pos != pos:
            raise RecordingError(
                f"{rec.where(t.seeker_msg, t.tick)}: the Seeker is sensed at {list(t.seeker.pos)} "
                f"but its Moves put it at {list(pos)}; {RE_RECORD}"
            )
        path = t.path_value if t.path is not None else None
        pbits = path_bits(path, cfg.shape) if path is not None else 0
        link.append(LinkTick(t.tick, pos, path, pbits, t.received))
        if t.move is not None:
            dr, dc = MOVES[t.move.move]
            pos = (pos[0] + dr, pos[1] + dc)
        elif i + 1 < len(run.ticks):  # its Move was left out: the next Sense says where it went
            pos = run.ticks[i + 1].seeker.pos
        else:
            break  # a truncated last tick
        if not (0 <= pos[0] < cfg.shape[0] and 0 <= pos[1] < cfg.shape[1]):
            raise RecordingError(
                f"{rec.where(t.move_msg or t.seeker_msg, t.tick)}: the move "
                f"{MOVE_NAMES[t.move.move] if t.move else '?'} leaves the map; {RE_RECORD}"
            )
        trail.append(pos)
        cost += float(true_cost[pos])
        steps = t.tick + 1
        if pos == cfg.goal:
            break
    return Decoded(trail, cost, trail[-1] == cfg.goal, steps, link)


@dataclass
class TopicStats:
    topic: str
    messages: int
    bytes: int
    encoding: str
    rate_hz: float = 0.0  # messages per second over the recording's duration


@dataclass
class Info:
    """Everything ``commap info`` shows (``to_dict`` is its ``--json``)."""

    file: str
    file_bytes: int
    complete: bool
    stop: str | None
    run_id: str
    scenario: str
    mode: str
    protocol_version: str
    versions: dict[str, str]
    duration_s: float
    outcome: str
    topics: list[TopicStats]
    # the accounting (none for a partial copy: ACCOUNTING, left out of its --json)
    ticks: int = 0
    reached: bool = False
    steps: int = 0
    cost: float = 0.0
    abstractions: int = 0
    paper_bits: int = 0  # Σ n_θ
    payload_bytes: int = 0
    padding_bits: int = 0
    theta_histogram: dict[str, int] = field(default_factory=dict)  # "θ name" -> count
    fi_bits: int = 0  # FI's bits on the ticks the Supporter flew (0 in U), as the world reports
    fi_route_messages: int = 0  # the ticks of the Supporter's route on this trail (also in U)
    fi_route_bits: int = 0  # what FI would have sent on them
    fi_route_bytes: int = 0
    r_bits: float | None = None
    paths: int = 0
    path_bits: int = 0
    path_bytes: int = 0
    zenoh_messages: int = 0
    zenoh_framing_bytes: int = 0
    tcp: dict[str, dict[str, int]] = field(default_factory=dict)
    robots: dict[str, dict[str, int]] = field(default_factory=dict)
    per_tick: list[dict[str, Any]] = field(default_factory=list)
    summary_agrees: bool | None = None  # the writer's summary metadata vs these figures
    start: str = ""  # the first and last messages' log times, ISO 8601 UTC
    end: str = ""
    attachments: list[dict[str, Any]] = field(default_factory=list)
    metadata: dict[str, int] = field(default_factory=dict)  # record name -> number of keys
    chunks: dict[str, Any] = field(default_factory=dict)
    crcs_checked: int = 0
    warnings: list[str] = field(default_factory=list)  # what `commap doctor` would report
    # the messages left out and the messages ticks lack (grouping.describe): key, tick, what
    problems: list[dict[str, Any]] = field(default_factory=list)
    messages: int = 0  # every message in the file, on every topic
    selection: dict[str, str] | None = None  # a filtered copy's selection (commap filter)
    partial: bool = False  # a selection that is not a whole run: no accounting
    # the scout route's fly messages (Supporter → world; simulation plane, not map bandwidth)
    flies: int = 0
    fly_bytes: int = 0

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        if self.partial:
            for k in ACCOUNTING:
                d.pop(k, None)
        return d


# the figures a partial copy cannot have (Info.to_dict leaves them out)
ACCOUNTING = [
    "ticks",
    "reached",
    "steps",
    "cost",
    "abstractions",
    "paper_bits",
    "payload_bytes",
    "padding_bits",
    "theta_histogram",
    "fi_bits",
    "fi_route_messages",
    "fi_route_bits",
    "fi_route_bytes",
    "r_bits",
    "paths",
    "path_bits",
    "path_bytes",
    "zenoh_messages",
    "zenoh_framing_bytes",
    "tcp",
    "robots",
    "per_tick",
    "summary_agrees",
]


def _outcome(rec: Recording, run: Run, dec: Decoded) -> str:
    max_steps = int(rec.scenario.get("max_steps", 0) or 0)
    if dec.reached:
        return "reached the goal"
    if run.abort is not None:
        return f"aborted at tick {len(run.ticks) - 1}: {run.abort.reason}"
    if max_steps and dec.steps >= max_steps:
        return "stopped at the step cap"
    if rec.selection is not None and run.end is None:
        return f"the copy ends at tick {len(run.ticks) - 1}: {rec.selection_text()}"
    if not rec.complete or run.end is None:
        return f"recording ends at tick {len(run.ticks) - 1} (the writer did not finish)"
    return "stopped at the step cap"


def _fi_per_tick(rec: Recording, run: Run, dec: Decoded, n: int) -> list[int]:
    """FI's bits tick by tick: differences of the cumulative :func:`fi_equivalent_bits`."""
    cells = supporter_cells(rec, run)
    cum = [fi_equivalent_bits(rec.config, dec.trail, t, supporter=cells) for t in range(n + 1)]
    return [b - a for a, b in zip(cum, cum[1:], strict=False)]


def _robots(rec: Recording) -> dict[str, dict[str, int]]:
    out = {}
    for robot, prefixes in SENDS.items():
        mine = [
            m for m in rec.messages if m.suffix.startswith(prefixes) and m.index not in rec.faults
        ]
        out[robot] = {"messages": len(mine), "bytes": sum(len(m.data) for m in mine)}
    return out


def _agrees(rec: Recording, info: Info) -> bool | None:
    s = rec.summary
    if s is None:
        return None
    ours = {
        "reached": str(info.reached),
        "steps": str(info.steps),
        "paper_bits": str(info.paper_bits),
        "payload_bytes": str(info.payload_bytes),
        "path_bits": str(info.path_bits),
        "path_bytes": str(info.path_bytes),
        "messages": str(info.abstractions),
        "fi_equivalent_bits": str(info.fi_bits),
    }
    if info.flies:
        ours.update(flies=str(info.flies), fly_bytes=str(info.fly_bytes))
    same = all(s.get(k) == v for k, v in ours.items())
    try:
        cost = float(s.get("cost", "nan"))
    except ValueError:  # a damaged summary string (a recovered file keeps what it cannot vouch for)
        return False
    return same and abs(cost - info.cost) <= 1e-9 * max(1.0, info.cost)


def _topics(rec: Recording) -> list[TopicStats]:
    topics: dict[str, TopicStats] = {}
    for m in rec.messages:
        ts = topics.setdefault(m.topic, TopicStats(m.topic, 0, 0, m.encoding))
        ts.messages += 1
        ts.bytes += len(m.data)
    return list(topics.values())


def _file(rec: Recording) -> dict[str, Any]:
    """The Info fields that come from the file alone (a partial copy has only these)."""
    times = [m.log_time for m in rec.messages]
    return {
        "file": str(rec.path),
        "file_bytes": rec.scan.size,
        "complete": rec.complete,
        "stop": rec.scan.stop,
        "run_id": rec.run_id,
        "scenario": str(rec.scenario.get("name", "?")),
        "mode": rec.config.mode,
        "protocol_version": rec.meta.get("protocol_version", "?"),
        "versions": {k: rec.meta[k] for k in ("commap", "eclipse-zenoh", "mcap") if k in rec.meta},
        "duration_s": (max(times) - min(times)) / 1e9 if times else 0.0,
        "topics": _topics(rec),
        "messages": len(rec.messages),
        "selection": rec.selection,
    }


def _partial(rec: Recording) -> Info:
    """A selection's Info: file, topics, selection; no accounting (module docstring)."""
    out = Info(**_file(rec), outcome=rec.selection_text(), partial=True)
    _file_facts(rec, None, out)
    return out


def info(rec: Recording) -> Info:
    """The accounting of ``rec``, every figure recomputed from the recorded bytes."""
    if rec.partial:
        return _partial(rec)
    run = ticks(rec)
    dec = decode_run(rec, run)
    link = [lt for lt in dec.link if lt.received is not None]
    n_msgs = len(link)
    by_theta = Counter(lt.received.theta for lt in link if lt.received)
    names = [t.name for t in rec.config.active_codebook.templates]
    flown = n_msgs if rec.config.mode != "u" else min(dec.steps, rec.config.t_max)
    fi = _fi_per_tick(rec, run, dec, flown)
    flies = [t.fly_msg for t in run.ticks if t.fly_msg is not None]
    paper_bits = sum(lt.received.bits for lt in link if lt.received)
    payload_bytes = sum(len(t.abstraction.data) for t in run.ticks if t.abstraction is not None)
    path_msgs = [t.path for t in run.ticks if t.path is not None]
    per_tick = [_tick_row(t, lt, fi, names) for t, lt in zip(run.ticks, dec.link, strict=False)]
    out = Info(
        **_file(rec),
        ticks=len(run.ticks),
        outcome=_outcome(rec, run, dec),
        reached=dec.reached,
        steps=dec.steps,
        cost=dec.cost,
        abstractions=n_msgs,
        paper_bits=paper_bits,
        payload_bytes=payload_bytes,
        padding_bits=8 * payload_bytes - paper_bits,
        theta_histogram={f"{th} {names[th]}": by_theta[th] for th in sorted(by_theta)},
        fi_bits=sum(fi) if rec.config.mode != "u" else 0,
        fi_route_messages=flown,
        fi_route_bits=sum(fi),
        fi_route_bytes=sum((b + 7) // 8 for b in fi),
        r_bits=paper_bits / sum(fi) if sum(fi) else None,
        paths=len(path_msgs),
        path_bits=sum(lt.path_bits for lt in dec.link),
        path_bytes=sum(len(m.data) for m in path_msgs),
        zenoh_messages=framing_messages(dec.steps, n_msgs),
        zenoh_framing_bytes=ZENOH_FRAMING_BYTES * framing_messages(dec.steps, n_msgs),
        tcp={role: dict(r.tcp) for role, r in sorted(run.reports.items())},
        robots=_robots(rec),
        per_tick=per_tick,
        flies=len(flies),
        fly_bytes=sum(len(m.data) for m in flies),
    )
    out.summary_agrees = _agrees(rec, out)
    _file_facts(rec, run, out)
    out.problems = [describe(f) for f in rec.problems()]
    return out


def _iso(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, UTC).isoformat(timespec="milliseconds")


def _file_facts(rec: Recording, run: Run | None, out: Info) -> None:
    """Dates, rates, attachments, metadata, chunks; the warnings `commap doctor` would give."""
    sc = rec.scan
    times = [m.log_time for m in rec.messages]
    if times:
        out.start, out.end = _iso(min(times)), _iso(max(times))
    for t in out.topics:
        t.rate_hz = t.messages / out.duration_s if out.duration_s > 0 else 0.0
    out.attachments = [
        {"name": a.name, "media_type": a.media_type, "bytes": len(a.data)}
        for a in sc.of(Attachment)
    ]
    out.metadata = {m.name: len(m.metadata) for m in sc.of(Metadata)}
    out.chunks = {
        "count": len(sc.chunks),
        "compression": sorted({c.compression or "none" for c in sc.chunks}),
        "compressed_bytes": sum(c.compressed for c in sc.chunks),
        "uncompressed_bytes": sum(c.uncompressed for c in sc.chunks),
    }
    out.crcs_checked = sc.crcs_checked
    out.warnings = list(sc.notes) + summary_problems(sc)
    if not sc.complete:
        out.warnings.append(f"not finished: {sc.stop}")
    # the last tick of a run an Abort ended may lack its Move: the abort came in its middle
    if run is not None:
        interrupted = run.abort is not None and run.end is None
        lacking = [tk for tk in run.ticks[: -1 if interrupted else None] if tk.move is None]
        for tk in lacking[:1]:
            out.warnings.append(f"tick {tk.tick} is not whole (no Move recorded)")
    if out.summary_agrees is False:
        out.warnings.append("the writer's summary metadata differs from the recorded bytes")


def _tick_row(t: Tick, lt: LinkTick, fi: list[int], names: list[str]) -> dict[str, Any]:
    row: dict[str, Any] = {"tick": t.tick, "pos": list(lt.pos)}
    if t.move is not None:
        row["move"] = MOVE_NAMES[t.move.move]
    if lt.received is not None and t.abstraction is not None:
        row.update(
            theta=lt.received.theta,
            template=names[lt.received.theta],
            k=len(lt.received.blocks),
            bits=lt.received.bits,
            payload_bytes=len(t.abstraction.data),
            fi_bits=fi[t.tick] if t.tick < len(fi) else None,
        )
    if lt.path is not None:
        row.update(path_moves=len(lt.path.moves), path_bits=lt.path_bits)
    return row
