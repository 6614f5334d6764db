"""The world's Zenoh node: the authority (truth, clock, sensing), the router and the recorder.

Start-up (DESIGN.md §5): the world opens in router mode and, until both robots have joined or
``join_timeout`` has passed, queries ``commap/<run>/hello/<role>`` with the Hello (protocol
version + the run's parameters). A robot that answers declares its ``joined`` token, sets up,
then declares its subscribers and its ``alive`` token; the world starts when it sees every
``alive`` token, so the robots' subscriptions are in place. Start order does not matter. What
the world says when a robot does not join, and the hello it repeats to a robot setting up (its
sign of life), are :mod:`world.joining`'s. A world that fails tells its robots
(:func:`tell_robots`), those still waiting for its hello too.

Then the same lockstep loop as in-process (:func:`world.episode.lockstep`) runs with
:class:`ZenohRobots`, which publishes the windows and waits for the path, the abstraction and the
move. Everything that crosses is recorded. Malformed bytes raise ``DecodeError`` (exit code 1);
an abort raises :class:`PeerLost` (exit code 2).

Outages (docs/protocol.md, "Outages"): a robot whose liveliness token disappears is *away*, not
dead: the tick waits for it. When it is back, and every ``RESEND_S`` without an answer, the tick's
Senses go out again; robots answer a repeat with the bytes they sent the first time, and a
message that comes twice (or an earlier tick's, told by its tick or tick tag) is dropped, neither
applied nor recorded, so the run and its recording are those of an unbroken run. A robot this
tick needs that is gone, or silent, longer than the peer timeout raises :class:`PeerLost`.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import logging
import queue
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt
import zenoh

from protocol import control, keys
from protocol.config import RunConfig
from protocol.errors import DecodeError

from .episode import (
    Ahead,
    Episode,
    Exchange,
    Window,
    fi_team_bits,
    lockstep,
    run_config,
)
from .errors import PeerLost, RecordingFailed, RunAborted
from .flight import expects_fly
from .joining import Joining
from .mapsource import build_map
from .recorder import Recorder
from .scenario import Scenario

log = logging.getLogger(__name__)
PEER_TIMEOUT_S = 60.0  # a robot gone or silent this long in the middle of a tick is lost
ROUTE_POLL_S = 1.0
ROUTE_MAX_S = 600.0  # the longest a finished world keeps routing other runs (it says so)
RESEND_S = 2.0  # a tick's Senses go again after this long without an answer (module docstring)
REPORT_TIMEOUT_S = 3.0
TELL_S = 2.0  # a failing world tells robots still waiting for its hello for this long
STATUS_PERIOD_S = 5.0  # the world logs the tick this often (INFO: what `commap world` prints)


class Tap(Protocol):
    """Something that sees every message the world records, as it records it (the live
    Foxglove server's feed: ``tools.recording.live``). Called in the world's thread: it must
    return at once, whatever happens to it (it is never waited for)."""

    def start(self, meta: dict[str, str], truth: npt.NDArray[np.float64]) -> None: ...

    def message(self, key: str, payload: bytes, log_time_ns: int) -> None: ...


@dataclass
class _Inbox:
    """Messages from the callbacks, in arrival order, for the world's one thread."""

    q: queue.Queue[tuple[str, bytes, int, int | None]] = field(default_factory=queue.Queue)

    def put(self, key: str, payload: bytes, tag: int | None = None) -> None:
        self.q.put((key, payload, time.time_ns(), tag))


def _on_sample(inbox: _Inbox) -> Callable[[zenoh.Sample], None]:
    def put(s: zenoh.Sample) -> None:
        att = s.attachment
        tag = keys.read_tick_tag(None if att is None else att.to_bytes())
        inbox.put(str(s.key_expr), s.payload.to_bytes(), tag)

    return put


class ZenohRobots:
    """The :class:`world.episode.Robots` of a distributed run."""

    def __init__(
        self,
        session: zenoh.Session,
        run_id: str,
        cfg: RunConfig,
        recorder: Recorder | None,
        pace_s: float = 0.0,
        peer_timeout_s: float = PEER_TIMEOUT_S,
        tap: Tap | None = None,
    ) -> None:
        self.tap = tap
        self.session, self.run, self.cfg, self.rec, self.pace_s = (
            session,
            run_id,
            cfg,
            recorder,
            pace_s,
        )
        self.peer_timeout_s = peer_timeout_s
        team = cfg.team
        self.roles = cfg.robots  # every robot's name
        self.seekers = [r for r in self.roles if r.startswith("seeker")]
        self.supporters = [r for r in self.roles if r.startswith("supporter")]
        link = (lambda name: name) if team else (lambda name: None)
        self.path_keys = {i: keys.path(run_id, link(n)) for i, n in enumerate(self.seekers)}
        self.move_keys = {i: keys.move(run_id, link(n)) for i, n in enumerate(self.seekers)}
        self.link_keys = {
            (j, i): keys.abstraction(run_id, link(sup), link(sk))
            for j, sup in enumerate(self.supporters)
            for i, sk in enumerate(self.seekers)
        }
        self.sensed_ahead: dict[int, int] = {}  # Supporter -> the tick whose Sense is out
        self.ahead: dict[int, bytes] = {}  # its bytes
        self.inbox = _Inbox()
        self.alive: set[str] = set()
        self.gone: dict[str, tuple[float, int]] = {}  # role -> (since, tick) while away
        self.back = False  # a robot came back: send it this tick's Senses again
        self.reports: dict[str, dict[str, int]] = {}
        self.tick = -1
        self._status_at = time.monotonic() + STATUS_PERIOD_S
        self.senses: dict[str, bytes] = {}  # this tick's Senses, to send again after an outage
        self.repeats = 0  # messages that came again after an outage (dropped, not recorded)
        block = zenoh.CongestionControl.BLOCK
        self._pub = {
            k: session.declare_publisher(k, congestion_control=block)
            for k in [keys.sense(run_id, r) for r in self.roles]
            + [keys.end(run_id), keys.abort(run_id)]
        }
        listen = [
            *self.path_keys.values(),
            *self.link_keys.values(),
            *self.move_keys.values(),
            keys.abort(run_id),
        ]
        # the scout route (a pair): the Supporter's fly to the next tick (docs/protocol.md §1.1)
        self.fly_key = keys.fly(run_id)
        listen += [self.fly_key] if cfg.route == "scout" else []
        listen += [keys.report(run_id, r) for r in self.roles]
        self._subs = [session.declare_subscriber(k, _on_sample(self.inbox)) for k in listen]
        self._live = session.liveliness().declare_subscriber(
            f"{keys.ROOT}/{run_id}/alive/**", self._on_liveliness, history=True
        )
        # who sends what (the robot a missing message waits on)
        self._owner = {k: self.seekers[i] for i, k in self.path_keys.items()}
        self._owner |= {k: self.seekers[i] for i, k in self.move_keys.items()}
        self._owner |= {k: self.supporters[j] for (j, _), k in self.link_keys.items()}
        if cfg.route == "scout":
            self._owner[self.fly_key] = self.supporters[0]

        self._joined = session.liveliness().declare_subscriber(
            f"{keys.ROOT}/{run_id}/joined/**", self._on_liveliness, history=True
        )
        self.joining = Joining(run_id, self.roles, peer_timeout_s)
        self.heard_from: dict[str, float] = {}  # role -> its last message (or the start)

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        rest = str(sample.key_expr).removeprefix(f"{keys.ROOT}/{self.run}/")
        what, _, role = rest.partition("/")  # alive/seeker/1: a team's robot name has a /
        kind = "+" if sample.kind == zenoh.SampleKind.PUT else "-"
        self.inbox.put(f"{'liveliness' if what == 'alive' else what}{kind}", role.encode())

    def _record(self, key: str, payload: bytes, t: int | None = None) -> None:
        if self.tap is not None:
            t = time.time_ns() if t is None else t
            self.tap.message(key, payload, t)
        if self.rec:
            self.rec.record(key, payload, t)
            if self.rec.error is not None:
                raise RecordingFailed(
                    f"the recording {self.rec.path} failed at tick {self.tick}: "
                    f"{self.rec.error.strerror or self.rec.error}; what came before is in the "
                    f"file (`commap recover {self.rec.path}` indexes it)"
                )

    def _publish(self, key: str, payload: bytes) -> None:
        self._record(key, payload)
        self._pub[key].put(payload)

    # ---- start-up ------------------------------------------------------------------------

    def handshake(self, join_timeout_s: float) -> None:
        """Hello every robot until it is alive, naming what went wrong (:mod:`world.joining`)."""
        log.info(
            "run %s: waiting for the %s (at most %.0f s)",
            self.run,
            " and the ".join(self.roles),
            join_timeout_s,
        )
        hellos = {r: control.encode(control.Hello(self.run, r, self.cfg)) for r in self.roles}
        while not self.joining.done():
            for role in self.joining.greet(self.session, hellos.__getitem__):
                log.info("run %s: the %s joined", self.run, role)
                self._record(keys.hello(self.run, role), hellos[role])
            self._drain_liveliness(0.05)
            self.joining.check(join_timeout_s)
        self.joining.roll_call(self.session, hellos.__getitem__)
        self.heard_from = dict.fromkeys(self.roles, time.monotonic())  # all alive: the start

    def _drain_liveliness(self, wait_s: float) -> None:
        """Handle what came (liveliness, aborts), waiting ``wait_s`` for the first."""
        try:
            key, payload, _, _ = self.inbox.q.get(timeout=wait_s)
            while True:
                self._handle_control(key, payload)
                key, payload, _, _ = self.inbox.q.get_nowait()
        except queue.Empty:
            return

    def _handle_control(self, key: str, payload: bytes) -> bool:
        """Liveliness and abort; True if the message was one of those.

        A token that disappears means the robot is away (frozen, or its link is down), not dead:
        the run waits for it up to the peer timeout (:meth:`_check_peers`)."""
        if key in ("joined+", "joined-"):
            self.joining.on_joined(payload.decode(), key == "joined+")
            return True
        if key == "liveliness+":
            role = payload.decode()
            self.alive.add(role)
            self.joining.on_alive(role)
            if role in self.heard_from:  # back: its link is up again
                self.heard_from[role] = time.monotonic()
            if self.gone.pop(role, None) is not None:
                log.info("the %s is back at tick %d", role, self.tick)
                self.back = True
            return True
        if key == "liveliness-":
            role = payload.decode()
            self.alive.discard(role)
            if role in self.roles and role not in self.gone:
                log.info("the %s's token disappeared at tick %d", role, self.tick)
                self.gone[role] = (time.monotonic(), self.tick)
            return True
        if key == keys.abort(self.run):
            self._record(key, payload)
            try:
                msg = control.decode(payload)
                reason = msg.reason if isinstance(msg, control.Abort) else str(msg)
            except DecodeError:
                reason = repr(payload[:80])
            raise RunAborted(f"run {self.run!r} aborted by a robot at tick {self.tick}: {reason}")
        return False

    def _heard(self, key: str) -> None:
        """A message on ``key`` is its sender's sign of life (repeats too)."""
        suffix = key.split("/", 2)[-1]
        role = self._owner.get(key) or suffix.removeprefix("report/")
        if role in self.roles:
            self.heard_from[role] = time.monotonic()

    def _check_peers(self, needed: set[str], now: float) -> None:
        """PeerLost when a robot this tick needs was gone, or silent, longer than the timeout.

        Silence is counted from the robot's own last message, not from the tick's start: a
        world that wakes from a freeze longer than the timeout finds its robots silent past it
        (they have stopped meanwhile), rather than giving them a timeout more. Before its first
        message a robot's sign of life is the moment every robot was alive (the lockstep's
        start)."""
        for role in sorted(needed):
            if role in self.gone:
                since, tick = self.gone[role]
                if now - since > self.peer_timeout_s:
                    raise PeerLost(
                        f"the {role} was gone for {now - since:.0f} s (its liveliness token "
                        f"disappeared at tick {tick}; --peer-timeout {self.peer_timeout_s:.0f} s)"
                    )
        silent_s = now - max(self.heard_from.get(r, now) for r in needed)
        if silent_s > self.peer_timeout_s:
            raise PeerLost(
                f"tick {self.tick}: the {' and the '.join(sorted(needed))} sent nothing for "
                f"{silent_s:.0f} s (--peer-timeout {self.peer_timeout_s:.0f} s)"
            )

    def _resend(self) -> None:
        """This tick's Senses again (not recorded): a robot answers a repeat with the same bytes."""
        for key, payload in self.senses.items():
            self._pub[key].put(payload)

    # ---- the lockstep exchange -----------------------------------------------------------

    def _repeat(self, key: str, payload: bytes, tag: int | None, got: dict[str, bytes]) -> bool:
        """True for a message that came again after an outage: one of an earlier tick (a Move
        names its tick, paths and abstractions are tagged), or this tick's a second time."""
        kind = keys.kind_of(key)
        if key not in self._owner:
            return False
        if kind in ("move", "fly"):
            try:
                mv = control.decode(payload)
            except DecodeError:
                return False  # step() names the bad bytes
            if isinstance(mv, control.Move) and mv.tick < self.tick:
                return True
            if isinstance(mv, control.Fly) and mv.tick <= self.tick:  # it names the next tick
                return True
        elif tag is not None and tag < self.tick:
            return True
        if key in got:
            if got[key] != payload:
                raise DecodeError(
                    f"tick {self.tick}: two different messages on {key} "
                    f"({len(got[key])} and {len(payload)} bytes)"
                )
            return True
        return False

    def _needed(self, missing: set[str]) -> set[str]:
        """The robots the tick waits on: per Seeker, the first of its chain path → the
        abstractions → move that is missing (whoever owes it)."""
        needed = set()
        for i in self.move_keys:
            chain = [[self.path_keys[i]], [k for (_, s), k in self.link_keys.items() if s == i]]
            chain.append([self.move_keys[i]])
            for step in chain:
                owed = [k for k in step if k in missing]
                if owed:
                    needed |= {self._owner[k] for k in owed}
                    break
        if self.fly_key in missing:  # the scout's fly, owed by the Supporter
            needed.add(self._owner[self.fly_key])
        return needed

    def _wait(self, want: set[str], ahead: dict[int, Ahead]) -> dict[str, bytes]:
        got: dict[str, bytes] = {}
        resent = time.monotonic()
        owed = {
            j: {k for (s, _), k in self.link_keys.items() if s == j and k in want} for j in ahead
        }
        while want - set(got):
            now = time.monotonic()
            self._check_peers(self._needed(want - set(got)), now)
            if self.back or now - resent > RESEND_S:
                self.back, resent = False, now
                self._resend()
            try:
                key, payload, t, tag = self.inbox.q.get(timeout=0.25)
            except queue.Empty:
                continue
            if self._handle_control(key, payload):
                continue
            self._heard(key)
            if self._repeat(key, payload, tag, got):
                self.repeats += 1
                continue
            self._record(key, payload, t)
            if key not in want:
                raise DecodeError(
                    f"tick {self.tick}: unexpected message on {key} ({len(payload)} bytes)"
                )
            got[key] = payload
            for j, mine in owed.items():
                early = ahead[j]
                if isinstance(early, Window) and key in mine and mine <= set(got):
                    self._sense_ahead(j, early)
                elif not isinstance(early, Window) and key == self.fly_key:
                    self._sense_ahead(j, early(payload))  # the move checked, then sensed there
        return got

    def _sense_ahead(self, j: int, ahead: Window) -> None:
        """Send Supporter ``j`` its Sense of the next tick now that it has answered this one.

        Its window depends on its route alone, so sending it now instead of after the Seekers'
        moves changes no result, and gives the Supporter the Seekers' decode, move and planning
        time to speculate on the next tick (``SupporterAgent.speculate``). The loop offers it
        only for a tick that surely comes (:func:`world.episode.sense_ahead`).
        """
        nxt = self.tick + 1
        sense = control.encode(control.Sense(nxt, ahead.pos, tuple(ahead.values)))
        self._publish(keys.sense(self.run, self.supporters[j]), sense)
        self.sensed_ahead[j], self.ahead[j] = nxt, sense

    def step(
        self,
        tick: int,
        seekers: dict[int, Window],
        supporters: dict[int, Window],
        ahead: dict[int, Ahead],
    ) -> Exchange:
        t0 = time.monotonic()
        self.tick = tick
        if t0 >= self._status_at:
            self._status_at = t0 + STATUS_PERIOD_S
            log.info("run %s: tick %d", self.run, tick)
        self.senses = {}
        want: set[str] = set()
        for i, w in sorted(seekers.items()):
            key = keys.sense(self.run, self.seekers[i])
            self.senses[key] = control.encode(control.Sense(tick, w.pos, tuple(w.values)))
            self._publish(key, self.senses[key])
            want.add(self.move_keys[i])
        for j, w in sorted(supporters.items()):
            key = keys.sense(self.run, self.supporters[j])
            if self.sensed_ahead.get(j) != tick:
                sense = control.encode(control.Sense(tick, w.pos, tuple(w.values)))
                self._publish(key, sense)
            else:
                sense = self.ahead[j]
            self.senses[key] = sense
            want |= {self.link_keys[(j, i)] for i in seekers}
        if supporters:
            want |= {self.path_keys[i] for i in seekers}
        if 0 in supporters and expects_fly(self.cfg, tick):
            want.add(self.fly_key)
        got = self._wait(want, ahead)
        moves = {}
        for i in sorted(seekers):
            key = self.move_keys[i]
            try:
                mv = control.decode(got[key])
            except DecodeError as exn:
                raise DecodeError(f"tick {tick}: {key}: {exn}") from None
            if not isinstance(mv, control.Move) or mv.tick != tick:
                raise DecodeError(
                    f"tick {tick}: expected the Move of tick {tick} on {key}, got {mv}"
                )
            moves[i] = mv.move
        if self.pace_s > 0:
            time.sleep(max(0.0, self.pace_s - (time.monotonic() - t0)))
        return Exchange(
            {i: got[k] for i, k in self.path_keys.items() if k in got},
            {link: got[k] for link, k in self.link_keys.items() if k in got},
            moves,
            {0: got[self.fly_key]} if self.fly_key in got else {},
        )

    def finish(self, ep: Episode) -> dict[str, dict[str, int]]:
        """Tell the robots the episode ended and collect their TCP reports (bounded).

        A robot's report is its acknowledgement of the End. One that is away when the End goes
        (its link down, frozen) would miss it and wait out its peer timeout: while a robot that
        has not reported is away, the world keeps waiting for it, up to the peer timeout, and
        sends the End again every ``RESEND_S`` and as soon as it is back (the same bytes; a
        robot that has left ignores it)."""
        end = control.encode(control.End(max(ep.steps - 1, 0), ep.reached, ep.steps, ep.cost))
        self._publish(keys.end(self.run), end)
        t0 = resent = time.monotonic()
        while set(self.roles) - set(self.reports):
            now = time.monotonic()
            away = (set(self.roles) - set(self.reports)) & set(self.gone)
            if now - t0 > (self.peer_timeout_s if away else REPORT_TIMEOUT_S):
                break
            if away and (self.back or now - resent > RESEND_S):
                self.back, resent = False, now
                self._pub[keys.end(self.run)].put(end)  # recorded once, above
            try:
                key, payload, t, _ = self.inbox.q.get(timeout=0.1)
            except queue.Empty:
                continue
            if self._handle_control(key, payload):
                continue
            if not key.startswith(f"{keys.ROOT}/{self.run}/report/"):
                continue  # robots leave after the end, repeats may still come: not a fault
            self._record(key, payload, t)
            try:
                msg = control.decode(payload)
            except DecodeError as exn:
                log.warning("%s: %s", key, exn)
                continue
            if isinstance(msg, control.Report):
                self.reports[msg.role] = msg.tcp
        return self.reports

    def abort(self, payload: bytes) -> None:
        """Publish the world's Abort (and record it if the recording still works)."""
        try:
            self._pub[keys.abort(self.run)].put(payload)
        except Exception:  # the session may already be closing; the abort is best effort
            log.debug("could not publish abort", exc_info=True)
        t = time.time_ns()
        if self.tap is not None:
            self.tap.message(keys.abort(self.run), payload, t)
        if self.rec and self.rec.error is None:
            self.rec.record(keys.abort(self.run), payload, t)


def summary_metadata(ep: Episode, reports: dict[str, dict[str, int]]) -> dict[str, Any]:
    out: dict[str, Any] = {
        "reached": ep.reached,
        "steps": ep.steps,
        "cost": ep.cost,
        "paper_bits": ep.paper_bits,
        "payload_bytes": ep.payload_bytes,
        "path_bits": ep.path_bits,
        "path_bytes": ep.path_bytes,
        "messages": ep.messages,
    }
    if ep.flies:  # the scout route's fly messages, apart from the map bandwidth
        out.update(flies=ep.flies, fly_bytes=ep.fly_bytes)
    if len(ep.seekers) > 1 or len(ep.links) > 1:  # a team: each robot's and each link's part
        for i, r in enumerate(ep.seekers):
            out |= {f"seeker/{i}.{k}": getattr(r, k) for k in ("reached", "steps", "cost")}
        for (j, i), link in sorted(ep.links.items()):
            name = f"supporter/{j}->seeker/{i}"
            out |= {
                f"{name}.{k}": getattr(link, k) for k in ("paper_bits", "payload_bytes", "messages")
            }
    for role, tcp in reports.items():
        for k, v in tcp.items():
            out[f"tcp.{role}.{k}"] = v
    return out


@dataclass
class WorldResult:
    episode: Episode
    reports: dict[str, dict[str, int]]
    fi_bits: int
    record: str | None


def serve_world(
    scen: Scenario,
    mode: str,
    open_session: Callable[[], zenoh.Session],
    run_id: str,
    record: str | None,
    pace_s: float = 0.0,
    join_timeout_s: float = 60.0,
    peer_timeout_s: float = PEER_TIMEOUT_S,
    say: Callable[[str], None] = log.warning,
    overwrite: bool = False,
    tap: Tap | None = None,
) -> WorldResult:
    """Run one distributed episode as the world, in the session ``open_session`` opens; then
    route other runs that use this world's router until they end (:func:`route_others`).
    ``tap`` sees every recorded message as it is recorded (also without a recording).

    Raises PeerLost / JoinTimeout / DecodeError / RecordingFailed, and whatever
    ``open_session`` raises."""
    cfg = run_config(scen, mode)
    truth = np.asarray(build_map(scen.map))
    meta = {
        "run_id": run_id,
        "mode": mode,
        "protocol_version": str(control.PROTOCOL_VERSION),
        "scenario": json.dumps(dataclasses.asdict(scen)),
        "commap": _version("commap"),
        "eclipse-zenoh": _version("eclipse-zenoh"),
        "mcap": _version("mcap"),
    }
    rec: Recorder | None = None
    if tap is not None:
        tap.start(meta, truth)
    try:
        with open_session() as session:
            # the recording is made once the router is up, so a world that cannot write it
            # can tell the robots waiting for it (a full disk at the start)
            token = session.liveliness().declare_token(keys.alive(run_id, "world"))
            robots: ZenohRobots | None = None
            try:
                rec = _recorder(record, meta, truth, overwrite) if record else None
                robots = ZenohRobots(session, run_id, cfg, rec, pace_s, peer_timeout_s, tap)
                robots.handshake(join_timeout_s)
                ep = lockstep(scen, cfg, robots)
                reports = robots.finish(ep)
            except BaseException as exn:
                why = "stopped by a signal" if isinstance(exn, KeyboardInterrupt) else str(exn)
                if not isinstance(exn, RunAborted):  # a robot's abort is the run's one Abort
                    tell_robots(session, run_id, cfg, robots, f"world: {why}")
                raise
            finally:
                token.undeclare()
            fi_bits = fi_team_bits(cfg, ep)
            if rec:
                rec.add_metadata(
                    "summary",
                    {
                        **summary_metadata(ep, reports),
                        "fi_equivalent_bits": fi_bits,
                        "repeats": robots.repeats,
                    },
                )
                rec.finish()
                if rec.error is not None:  # the run is whole; its file's end is not
                    raise RecordingFailed(
                        f"the recording {rec.path} could not be finished: "
                        f"{rec.error.strerror or rec.error}; what came before is in the file "
                        f"(`commap recover {rec.path}` indexes it)"
                    )
            route_others(session, run_id, say)
        return WorldResult(ep, reports, fi_bits, str(rec.path) if rec else None)
    finally:
        if rec:
            rec.finish()


def tell_robots(
    session: zenoh.Session,
    run_id: str,
    cfg: RunConfig,
    robots: ZenohRobots | None,
    reason: str,
    within_s: float = TELL_S,
) -> None:
    """A failing world's last word: the Abort on the run's abort key (robots that answered its
    hello hear it, and the recording keeps it), and, for up to ``within_s``, in place of the
    hello to each role that has not answered yet (a robot still waiting for a hello then
    stops at once instead of waiting out its join timeout). Best effort: the session may be
    closing."""
    payload = control.encode(control.Abort(reason[: control.MAX_TEXT]))
    try:
        if robots is not None:
            robots.abort(payload)
        else:
            session.put(keys.abort(run_id), payload)
        roles = cfg.robots
        answered = robots.joining.answered() if robots is not None else set()
        todo = [r for r in roles if r not in answered]
        give_up = time.monotonic() + within_s
        while todo and time.monotonic() < give_up:
            for role in list(todo):
                for reply in session.get(keys.hello(run_id, role), payload=payload, timeout=0.25):
                    if reply.ok is not None:
                        todo.remove(role)
                        break
            time.sleep(0.1)
        time.sleep(0.05)  # let the abort leave before the session closes
    except Exception:  # the session may already be closing; the abort is best effort
        log.debug("could not tell the robots", exc_info=True)


def other_runs(session: zenoh.Session, run_id: str) -> set[str]:
    """The runs other than ``run_id`` with a robot on this network (their robots' liveliness
    tokens; a world's token alone is not a run this router serves)."""
    runs = set()
    for reply in session.liveliness().get(f"{keys.ROOT}/*/alive/*", timeout=1.0):
        if reply.ok is not None:
            _, run, _, role = str(reply.ok.key_expr).split("/", 3)
            if role in control.ROLES:
                runs.add(run)
    return runs - {run_id}


def route_others(
    session: zenoh.Session, run_id: str, say: Callable[[str], None], bound_s: float = ROUTE_MAX_S
) -> None:
    """Keep routing while robots of other runs go through this world's router (a shared router
    must outlive the runs it serves), at most ``bound_s``: a stranger's token could otherwise
    keep it up for ever. Only a world that listens routes others."""
    others = other_runs(session, run_id)
    if not others:
        return
    say(
        f"run {run_id} done; still routing run(s) {', '.join(sorted(others))} (their robots use "
        f"this router) until they end, at most {bound_s:.0f} s"
    )
    give_up = time.monotonic() + bound_s
    while others:
        if time.monotonic() >= give_up:
            say(f"stopped routing run(s) {', '.join(sorted(others))} after {bound_s:.0f} s")
            return
        time.sleep(ROUTE_POLL_S)
        others = other_runs(session, run_id)


def _recorder(
    path: str, meta: dict[str, str], truth: np.ndarray, overwrite: bool = False
) -> Recorder:
    try:
        return Recorder(path, meta, truth, overwrite)
    except FileExistsError:
        raise RecordingFailed(
            f"the recording {path} exists already; a recording is never written over: choose "
            "another --record path (or --force to replace it)"
        ) from None
    except OSError as exn:
        raise RecordingFailed(
            f"cannot write the recording {path}: {exn.strerror or exn}; choose another --record "
            "path (or --record '' for none)"
        ) from None


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"
