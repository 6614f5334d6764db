"""``commap replay``: run fresh agents on a recording (``--verify``), or publish it again.

Verification feeds the recorded messages, tick by tick, to a fresh :class:`SeekerAgent` and a
fresh :class:`SupporterAgent` (whose mirror of the Seeker's knowledge drives its encoder) built
from the recorded Hello's config, and checks, in the order the run produced them:

- ``path``: the Path the Seeker plans from its recorded window equals the recorded bytes;
- ``abstraction``: the Supporter's choice from its recorded window and the recorded Path equals
  the recorded bytes;
- ``move``: the Seeker's Move after the recorded Abstraction equals the recorded bytes;
- ``estimate``: the Seeker's estimate equals, exactly, an independent decoding (a second
  :class:`~protocol.decoder.Decoder`) of the knowledge rebuilt from the recorded bytes alone;
- ``mirror``: while the Supporter flies, its mirror decodes to the Seeker's estimate on every
  cell whose value it knows (the codec contract: the encoder predicts the decoder).

The first difference stops the replay and is reported as a :class:`Divergence`. A replay that
reproduces every byte then checks what the agents cannot see (:mod:`tools.recording.evidence`):
a sensed window unlike the attached true map, an End unlike the recorded Moves, bits, summary or
counters unlike the payloads; each is a :class:`~tools.recording.evidence.Contradiction`.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from protocol import control
from protocol.config import RunConfig
from protocol.decoder import Decoder
from protocol.errors import ProtocolError
from protocol.grid import MOVE_NAMES
from protocol.link import SeekerModel
from seeker.agent import SeekerAgent
from supporter.agent import SupporterAgent

from .evidence import Contradiction, contradictions
from .grouping import ticks
from .model import Msg, Recording, RecordingError, Run, Tick

FloatArray = npt.NDArray[np.float64]
MAX_SHOWN_BYTES = 24


@dataclass(frozen=True, slots=True)
class Divergence:
    """The first place where the fresh agents and the recording differ."""

    tick: int
    topic: str
    expected: str
    got: str
    msg: Msg | None = None  # the recorded message that disagrees (None: none was recorded)

    def __str__(self) -> str:
        which = (
            f" (message #{self.msg.index} on {self.msg.topic}, record at byte {self.msg.offset})"
            if self.msg is not None
            else " (no such message recorded)"
            if self.topic in ("path", "abstraction", "move")
            else ""
        )
        return f"tick {self.tick}, {self.topic}{which}: expected {self.expected}, got {self.got}"


@dataclass(frozen=True, slots=True)
class Verification:
    ticks: int  # ticks replayed in full
    messages: int  # recorded messages reproduced byte for byte
    estimates: int  # estimates checked
    divergence: Divergence | None
    ended: bool  # the run's End (or Abort) was recorded: the recording is not cut short
    contradictions: tuple[Contradiction, ...] = ()  # checked once nothing diverged

    @property
    def ok(self) -> bool:
        return self.divergence is None and not self.contradictions


@dataclass(frozen=True, slots=True)
class Step:
    """What the fresh agents produced at one tick (None where they send nothing)."""

    tick: int
    path: bytes | None
    abstraction: bytes | None
    move: bytes | None
    estimate: FloatArray  # the Seeker's estimate after the tick (what it moved on)
    plan: list[tuple[int, int]]  # the Seeker's plan after the tick, from its position
    known: npt.NDArray[np.bool_]  # the cells it measured or was sent something about (flat)


def _show(data: bytes | None, decoded: object = None) -> str:
    if data is None:
        return "nothing"
    hx = data[:MAX_SHOWN_BYTES].hex() + ("…" if len(data) > MAX_SHOWN_BYTES else "")
    return f"{len(data)} B {hx}" + (f" ({decoded})" if decoded is not None else "")


def _move_text(data: bytes | None) -> str:
    try:
        m = control.decode(data or b"")
    except ProtocolError:
        return _show(data)
    return _show(data, f"{MOVE_NAMES[m.move]}" if isinstance(m, control.Move) else m)


class Replayer:
    """Fresh agents driven by the recorded messages of one tick at a time."""

    def __init__(self, cfg: RunConfig, *, check: bool = False, supporter: bool = True) -> None:
        """``supporter=False``: the Seeker alone, fed the recorded Abstractions (a viewer needs
        only its estimate and plan; the Supporter's encoder is the costly half of a tick)."""
        self.cfg = cfg
        self.seeker = SeekerAgent(cfg)
        self.supporter = SupporterAgent(cfg) if cfg.mode != "u" and (supporter or check) else None
        self.check = check
        self.model = SeekerModel(cfg)
        self.decoder = Decoder()

    def step(self, t: Tick, helped: bool) -> Step:
        """Feed tick ``t`` (recorded inputs) to the agents; returns what they produced.

        The recorded Path and Abstraction are what is passed on, as in the run.
        """
        path = self.seeker.on_sense(t.tick, t.seeker.pos, t.seeker.values)
        made = None
        if helped and t.supporter and t.path and t.abstraction:
            if self.supporter is not None:
                self.supporter.on_sense(t.tick, t.supporter.pos, t.supporter.values)
                made = self.supporter.on_path(t.path.data).payload
            # a verifier stops at the first difference, and a recorded abstraction unlike the
            # one made may not even decode: it is passed on only when it is the same bytes
            if made == t.abstraction.data or not self.check:
                self.seeker.on_abstraction(t.abstraction.data)
        try:
            move: bytes | None = control.encode(control.Move(t.tick, self.seeker.next_move()))
        except RuntimeError:  # at the goal: the Seeker has no move
            move = None
        plan = list(self.seeker.plan.path) if self.seeker.plan is not None else []
        known = np.zeros(self.seeker.estimate.size, dtype=bool)
        known[self.seeker.knowledge.touched] = True  # measured, or in a row it was sent
        return Step(t.tick, path if helped else None, made, move, self.seeker.estimate, plan, known)

    def reference(self, t: Tick, helped: bool) -> FloatArray:
        """An independent decoding of the knowledge the recorded bytes give the Seeker."""
        self.model.seeker_at(t.seeker.pos, t.seeker.values)
        if helped and t.abstraction is not None:
            self.model.abstraction(t.tick, t.abstraction.data)
        return self.decoder.decode(self.model.knowledge).x

    def mirror(self) -> FloatArray | None:
        if self.supporter is None:
            return None
        return self.supporter.decoder.decode(self.supporter.mirror).x


def _compare_estimate(
    tick: int,
    topic: str,
    want: FloatArray,
    got: FloatArray,
    cols: int,
    mask: npt.NDArray[np.bool_] | None = None,
) -> Divergence | None:
    sel = np.ones(want.shape, bool) if mask is None else mask
    bad = np.flatnonzero(sel & ~((want == got) | (np.isnan(want) & np.isnan(got))))
    if not bad.size:
        return None
    j = int(bad[0])
    return Divergence(
        tick,
        topic,
        f"x[{j // cols}, {j % cols}] = {want[j]!r}",
        f"{got[j]!r} ({bad.size} cells differ, max |Δ| {np.nanmax(np.abs(want - got)[bad]):.3g})",
    )


def _check_tick(rp: Replayer, t: Tick, helped: bool, cols: int) -> tuple[int, Divergence | None]:
    """Replay one tick; returns (messages reproduced, first divergence)."""
    s = rp.step(t, helped)
    n, cut = 0, t.move_msg is None  # the writer stopped inside this tick
    pairs: list[tuple[str, Msg | None, bytes | None]] = []
    if helped:
        pairs += [("path", t.path, s.path), ("abstraction", t.abstraction, s.abstraction)]
    pairs.append(("move", t.move_msg, s.move))
    for topic, rec, got in pairs:
        if rec is None and cut:
            continue  # not recorded: nothing to compare with
        want = rec.data if rec is not None else None
        if want != got:
            show = _move_text if topic == "move" else _show
            return n, Divergence(t.tick, topic, show(want), show(got), rec)
        n += 1
    if cut:
        return n, None
    d = _compare_estimate(t.tick, "estimate", rp.reference(t, helped), s.estimate, cols)
    mirror = rp.mirror() if helped else None
    if d is None and mirror is not None:
        d = _compare_estimate(t.tick, "mirror", s.estimate, mirror, cols, np.isfinite(mirror))
    if d is not None:  # the Abstraction it was decoded from (else the Seeker's Sense)
        d = dataclasses.replace(d, msg=t.abstraction if helped else t.seeker_msg)
    return n, d


def verify(
    rec: Recording, progress: Callable[[Iterator[Tick], int], Iterator[Tick]] | None = None
) -> Verification:
    """Replay ``rec`` with fresh agents and compare everything they produce (module docstring);
    ``progress`` wraps the ticks (a progress bar)."""
    run = ticks(rec)  # undecodable bytes are left out (faults), not divergences
    rp = Replayer(rec.config, check=True)
    cols, ended = rec.config.shape[1], run.end is not None or run.abort is not None
    done = n_msgs = 0
    for t in (progress or (lambda it, n: it))(iter(run.ticks), len(run.ticks)):
        try:
            n, d = _check_tick(rp, t, run.helped(rec.config, t.tick), cols)
        except ProtocolError as exn:  # a recorded abstraction equal to the one made, yet bad
            raise rec.bad_bytes(t.abstraction or t.seeker_msg, exn, t.tick) from None
        n_msgs += n
        if d is not None:
            return Verification(done, n_msgs, done, d, ended)
        done += t.move_msg is not None
    return Verification(done, n_msgs, done, None, ended, tuple(contradictions(rec, run)))


def replay_steps(rec: Recording, run: Run | None = None) -> Iterator[tuple[Tick, Step]]:
    """The fresh Seeker's state after every recorded tick (for pictures); the Seeker alone, fed
    the recorded Abstractions (``Step.abstraction`` is None)."""
    run = run or ticks(rec)
    rp = Replayer(rec.config, supporter=False)
    for t in run.ticks:
        try:
            yield t, rp.step(t, run.helped(rec.config, t.tick))
        except ProtocolError as exn:
            raise rec.bad_bytes(t.abstraction or t.seeker_msg, exn, t.tick) from None


def republish(
    rec: Recording,
    session: Any,  # a zenoh.Session (zenoh is imported by the command that opens it)
    rate: float = 1.0,
    run_id: str | None = None,
    wait_s: float = 5.0,
) -> Iterator[Msg]:
    """Put every recorded ``commap/<run>/…`` message on its key at the recorded pace × ``rate``.

    Yields each message once it is published. ``run_id`` publishes under ``commap/<run_id>/``
    instead. Waits (at most ``wait_s``) until some subscriber matches one of the keys, since puts
    made before a remote subscriber is known are lost (DESIGN.md §5).
    """
    if not rate > 0:
        raise RecordingError(
            f"--rate {rate} must be > 0 (1 = the recorded pace, 2 = twice as fast)"
        )
    msgs = [m for m in rec.messages if m.suffix]
    if not msgs:
        return
    import zenoh

    block = zenoh.CongestionControl.BLOCK
    run = run_id or rec.run_id
    pubs = {
        m.suffix: session.declare_publisher(f"commap/{run}/{m.suffix}", congestion_control=block)
        for m in msgs
    }
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline and not any(_matched(p) for p in pubs.values()):
        time.sleep(0.02)
    time.sleep(0.1 if wait_s > 0 else 0.0)  # let the subscriber's declaration settle everywhere
    t0, first = time.monotonic(), msgs[0].log_time
    for m in msgs:
        due = (m.log_time - first) / 1e9 / rate
        ahead = due - (time.monotonic() - t0)
        if ahead > 0:
            time.sleep(ahead)
        pubs[m.suffix].put(m.data)
        yield m
    for p in pubs.values():
        p.undeclare()


def _matched(pub: Any) -> bool:
    status: object = pub.matching_status  # a MatchingStatus at run time (a bool in the stubs)
    return bool(getattr(status, "matching", status))
