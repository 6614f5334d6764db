"""A recording's messages grouped by tick; what fits nowhere is left out and named (a Fault).

:func:`ticks` reads the messages in file order, as the world recorded them: the Seeker's Sense of
tick t opens tick t, and every lockstep message until the next one belongs to it (the world
records a tick's Path, Abstraction and Move while that tick is going on; the Supporter's Sense of
tick t+1 may come right after the Abstraction of tick t, sent ahead of its tick). Each message is
decoded as its receiver would decode it — an Abstraction with the Seeker's knowledge at that
point (:class:`protocol.link.SeekerModel`) — and takes its slot in the tick only if it decodes
and the slot is free. A message that does not decode, is of an unexpected key, of a tick that
never began or is over, of a tick whose Supporter has landed, or that comes a second time (the
same bytes: a duplicate; other bytes: a second one) is a :class:`~tools.recording.model.Fault`:
left out of the run, so the rest reads as if it had never been recorded, and reported once
(key, tick, what was wrong). A tick that lacks a message it needs is reported the same way
(a fault without a message). Nothing here raises on a message: a recording that holds a
stranger's bytes stays readable around them.
"""

from __future__ import annotations

from typing import Any

from protocol import control
from protocol.errors import ProtocolError
from protocol.link import SeekerModel
from protocol.messages import decode_path
from world.flight import expects_fly

from .model import Fault, FaultLog, Msg, Recording, RecordingError, Run, Tick

ROLES = ("seeker", "supporter")
RUN_KEYS = ("path", "abstraction", "move", "fly", "end", "abort")
ROLE_KEYS = ("hello", "sense", "report")


class _Skip(Exception):
    """This message is left out of the run; ``what`` says why."""

    def __init__(self, what: str) -> None:
        super().__init__(what)
        self.what = what


def _decode(m: Msg, shape: tuple[int, int] | None = None, window: int | None = None) -> Any:
    try:
        return control.decode(m.data, shape=shape, window=window)
    except ProtocolError as exn:
        raise _Skip(f"undecodable bytes: {exn}") from None


def _expect(msg: Any, kind: type, name: str) -> None:
    if not isinstance(msg, kind):
        raise _Skip(f"expected {name}, got {type(msg).__name__} {msg}")


def key_problem(suffix: str, mode: str) -> str | None:
    """Why a key under ``commap/<run>/`` is not one this run's messages use (None if it is)."""
    head, _, role = suffix.partition("/")
    if head in RUN_KEYS and not role:
        return None
    if head in ROLE_KEYS and role in ROLES:
        if role == "supporter" and mode == "u":
            return "unexpected key: a U run has no Supporter"
        return None
    return "unexpected key: no message of the protocol is published on it"


class Grouper:
    """Groups messages fed one at a time (:meth:`offer`, then :meth:`finish`); faults are
    remembered on ``rec`` (a recording, or a live run's :class:`~.model.FaultLog`)."""

    def __init__(self, rec: FaultLog) -> None:
        self.rec, self.cfg, self.run = rec, rec.config, Run()
        self.model = SeekerModel(rec.config)
        self.ahead: dict[int, tuple[control.Sense, Msg]] = {}  # Supporter Senses sent ahead

    @property
    def at(self) -> int | None:
        """The tick going on (None before tick 0)."""
        return self.run.ticks[-1].tick if self.run.ticks else None

    def current(self, what: str, helped: bool = False) -> Tick:
        if not self.run.ticks:
            raise _Skip(f"{what} before tick 0 began")
        t = self.run.ticks[-1]
        if helped and not self.run.helped(self.cfg, t.tick):
            why = (
                "a U run has no Supporter"
                if self.cfg.mode == "u"
                else (f"the Supporter's route ended at tick {self.cfg.t_max}")
            )
            raise _Skip(f"{what} in tick {t.tick}, but {why}")
        return t

    def take(self, t: Tick, slot: str, m: Msg, name: str) -> None:
        """Put ``m`` in ``t``'s slot, unless a message holds it already."""
        held: Msg | None = getattr(t, slot)
        if held is not None:
            if held.data == m.data:
                raise _Skip(f"a duplicate of message #{held.index} (the same bytes again)")
            raise _Skip(
                f"a second {name} in tick {t.tick} ({len(m.data)} B; message "
                f"#{held.index}, {len(held.data)} B, is the tick's)"
            )
        setattr(t, slot, m)
        self.run.tick_of[m.index] = t.tick

    def offer(self, m: Msg) -> None:
        """Take ``m`` into its tick, or leave it out as a fault (never raises on a message)."""
        if m.index in self.rec.faults:  # a Hello left out at opening, or by an earlier call
            f = self.rec.faults[m.index]
            assert isinstance(f, Fault)
            self.run.faults.append(f)
            return
        try:
            self.add(m)
        except _Skip as skip:
            self.fault(m, skip.what)

    def add(self, m: Msg) -> None:
        s = m.suffix
        if not s or s.startswith("hello/"):
            if s and (why := key_problem(s, self.cfg.mode)) is not None:
                raise _Skip(why)
            return  # not a run message (another topic), or a Hello (read at opening)
        why = key_problem(s, self.cfg.mode)
        if why is not None:
            raise _Skip(why)
        getattr(self, "_" + s.replace("/", "_"))(m)

    def _sense_seeker(self, m: Msg) -> None:
        msg = _decode(m, self.cfg.shape, self.cfg.seeker_window)
        _expect(msg, control.Sense, "a Sense")
        n = len(self.run.ticks)
        if msg.tick != n:
            if self.run.ticks and msg.tick == n - 1:
                self.take(self.run.ticks[-1], "seeker_msg", m, "Seeker Sense")
            raise _Skip(
                f"a Sense of tick {msg.tick} when tick {n} is the next to begin"
                + (" (that tick is over)" if msg.tick < n else " (the ticks between never began)")
            )
        self.model.seeker_at(msg.pos)
        self.run.tick_of[m.index] = msg.tick
        t = Tick(msg.tick, msg, m)
        self.run.ticks.append(t)
        if msg.tick in self.ahead:
            early, early_m = self.ahead.pop(msg.tick)
            try:
                self.current("a Supporter Sense", helped=True)
                t.supporter, t.supporter_msg = early, early_m
                self.run.tick_of[early_m.index] = msg.tick
            except _Skip as skip:
                self.fault(early_m, skip.what)

    def _sense_supporter(self, m: Msg) -> None:
        msg = _decode(m, self.cfg.shape, self.cfg.supporter_window)
        _expect(msg, control.Sense, "a Sense")
        n = len(self.run.ticks)
        if msg.tick == n:  # sent ahead of its tick (world.node._sense_ahead)
            if msg.tick in self.ahead:
                held = self.ahead[msg.tick][1]
                same = held.data == m.data
                raise _Skip(
                    f"a duplicate of message #{held.index} (the same bytes again)"
                    if same
                    else f"a second Supporter Sense of tick {msg.tick} (message #{held.index} "
                    "is the tick's)"
                )
            self.ahead[msg.tick] = (msg, m)
            return
        t = self.current("a Supporter Sense", helped=True)
        if msg.tick != t.tick:
            raise _Skip(f"a Supporter Sense of tick {msg.tick} during tick {t.tick}")
        if t.supporter_msg is None:
            t.supporter = msg
        self.take(t, "supporter_msg", m, "Supporter Sense")

    def _path(self, m: Msg) -> None:
        t = self.current("a Path", helped=True)
        if t.path is not None:
            self.take(t, "path", m, "Path")  # a duplicate or a second one: raises
        try:
            t.path_value = decode_path(m.data, self.cfg.shape)
        except ProtocolError as exn:
            raise _Skip(f"undecodable bytes: {exn}") from None
        self.take(t, "path", m, "Path")

    def _abstraction(self, m: Msg) -> None:
        t = self.current("an Abstraction", helped=True)
        if t.abstraction is not None:
            self.take(t, "abstraction", m, "Abstraction")  # a duplicate or a second one: raises
        try:  # adds its rows to the Seeker's knowledge only if it decodes
            t.received = self.model.abstraction(t.tick, m.data)
        except ProtocolError as exn:
            raise _Skip(f"undecodable bytes: {exn}") from None
        self.take(t, "abstraction", m, "Abstraction")

    def _move(self, m: Msg) -> None:
        msg = _decode(m)
        _expect(msg, control.Move, "a Move")
        t = self.current("a Move")
        if msg.tick != t.tick:
            when = "never began" if msg.tick > t.tick else "is over"
            raise _Skip(f"a Move of tick {msg.tick} during tick {t.tick} (tick {msg.tick} {when})")
        if t.move_msg is None:
            t.move = msg
        self.take(t, "move_msg", m, "Move")

    def _fly(self, m: Msg) -> None:
        """The scout route's next cell: the Seeker's model decodes the next tick's Abstraction
        around it (as the Seeker computed it itself). The Supporter sends it after the tick's
        Abstraction, but on another key, so the world may receive (and record) it first:
        either order decodes the same, since the tick's Abstraction is centred on this tick's
        cell, which the previous tick's Fly gave."""
        msg = _decode(m)
        _expect(msg, control.Fly, "a Fly")
        t = self.current("a Fly", helped=True)
        if msg.tick != t.tick + 1 or not expects_fly(self.cfg, t.tick):
            raise _Skip(f"a Fly to tick {msg.tick} during tick {t.tick}")
        if t.fly_msg is None:
            t.fly = msg
        self.take(t, "fly_msg", m, "Fly")
        self.model.supporter_moved(msg.pos)

    def _end(self, m: Msg) -> None:
        msg = _decode(m)
        _expect(msg, control.End, "an End")
        self._once("end", m, msg, "End")

    def _abort(self, m: Msg) -> None:
        msg = _decode(m)
        _expect(msg, control.Abort, "an Abort")
        self._once("abort", m, msg, "Abort")

    def _once(self, slot: str, m: Msg, msg: Any, name: str) -> None:
        held = self.run.once.get(slot)
        if held is not None:
            same = held.data == m.data
            raise _Skip(
                f"a duplicate of message #{held.index} (the same bytes again)"
                if same
                else f"a second {name} (message #{held.index} is the run's)"
            )
        self.run.once[slot] = m
        setattr(self.run, slot, msg)

    def _report_seeker(self, m: Msg) -> None:
        self._report(m, "seeker")

    def _report_supporter(self, m: Msg) -> None:
        self._report(m, "supporter")

    def _report(self, m: Msg, role: str) -> None:
        msg = _decode(m)
        _expect(msg, control.Report, "a Report")
        if msg.role != role:
            raise _Skip(f"a Report of the {msg.role} on the {role}'s key")
        self._once(f"report/{role}", m, None, "Report")
        self.run.reports[role] = msg

    def fault(self, m: Msg, what: str) -> None:
        self.run.faults.append(self.rec.fault(m, self.at, what))

    def finish(self) -> None:
        run, cfg = self.run, self.cfg
        if run.end is not None:  # a run cut short may hold one; a finished run never
            for tick, (_, early_m) in sorted(self.ahead.items()):
                self.fault(early_m, f"a Supporter Sense of tick {tick}, which never began")
        for t in run.ticks:
            last = t is run.ticks[-1]
            if t.move is None and not last:
                self.gap(t, "move", "no Move recorded (the next tick's Sense gives the position)")
            helped = run.helped(cfg, t.tick)
            if helped and t.move is not None:
                for slot, key, name in (
                    ("supporter_msg", "sense/supporter", "Supporter Sense"),
                    ("path", "path", "Path"),
                    ("abstraction", "abstraction", "Abstraction"),
                ):
                    if getattr(t, slot) is None:
                        self.gap(t, key, f"a Move but no {name} recorded")
                if expects_fly(cfg, t.tick) and t.fly_msg is None and (not last or run.end):
                    self.gap(t, "fly", "a Move but no Fly recorded (the scout's next cell)")

    def gap(self, t: Tick, suffix: str, what: str) -> None:
        f = self.rec.gap(t.tick, f"commap/{self.rec.run_id}/{suffix}", what)
        self.run.faults.append(f)


def ticks(rec: Recording) -> Run:
    """Group the lockstep messages by tick (module docstring); never raises on a message.

    A team's recording is not grouped here (its ticks hold a message per robot and per link):
    :class:`RecordingError` names the tools that read one (``tools.recording.team``)."""
    if rec.config.team:
        raise RecordingError(
            f"{rec.path} is a team's recording ({len(rec.config.seekers)} Seekers, "
            f"{rec.config.supporters} Supporters); this tool reads a pair's only so far: use "
            f"`commap info`, `commap doctor`, `commap replay --verify` or `commap cat --raw`"
        )
    g = Grouper(rec)
    for m in rec.messages:
        g.offer(m)
    g.finish()
    return g.run


def supporter_cells(rec: Recording, run: Run) -> list[tuple[int, int]]:
    """The Supporter's cell at each tick of its route: the fixed route, or under the scout route
    its start and then every recorded Fly (the path it chose, as the world accepted it)."""
    cfg = rec.config
    if cfg.route == "fixed":
        return list(cfg.supporter_route)
    return [cfg.supporter_route[0], *(t.fly.pos for t in run.ticks if t.fly is not None)]


def describe(f: Fault) -> dict[str, Any]:
    """A fault as ``info --json`` lists it."""
    return {
        "index": f.msg.index if f.msg is not None else None,
        "key": f.key,
        "tick": f.tick,
        "what": f.what,
        "left_out": f.msg is not None,
    }
