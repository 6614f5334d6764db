"""The world's Zenoh node: the authority (truth, clock, sensing), the router and the recorder.

Start-up (DESIGN.md §5): the world opens in router mode and, until both robots have joined or
``join_timeout`` has passed, queries ``commap/<run>/hello/<role>`` with the Hello (protocol
version + the run's parameters). A robot that answers then declares its subscribers and a
liveliness token; the world starts when it sees the token, so the robot's subscriptions are in
place. Start order does not matter.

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
from typing import Any

import numpy as np
import zenoh

from protocol import control, keys
from protocol.config import RunConfig
from protocol.errors import DecodeError

from .episode import (
    Episode,
    Exchange,
    Window,
    fi_team_bits,
    lockstep,
    run_config,
)
from .errors import DuplicateRobot, JoinTimeout, PeerLost, RecordingFailed
from .mapsource import build_map
from .recorder import Recorder
from .scenario import Scenario

log = logging.getLogger(__name__)
PEER_TIMEOUT_S = 60.0  # a robot gone or silent this long in the middle of a tick is lost
ROUTE_POLL_S = 1.0
RESEND_S = 2.0  # a tick's Senses go again after this long without an answer (module docstring)
REPORT_TIMEOUT_S = 3.0
STATUS_PERIOD_S = 5.0  # the world logs the tick this often (INFO: what `commap world` prints)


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
    ) -> None:
        self.session, self.run, self.cfg, self.rec, self.pace_s = (
            session,
            run_id,
            cfg,
            recorder,
            pace_s,
        )
        self.peer_timeout_s = peer_timeout_s
        team = cfg.team
        self.seekers = [keys.robot("seeker", i, team) for i in range(len(cfg.seekers))]
        self.supporters = [keys.robot("supporter", j, team) for j in range(cfg.supporters)]
        self.roles = (*self.seekers, *self.supporters)  # every robot's name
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
        listen += [keys.report(run_id, r) for r in self.roles]
        self._subs = [session.declare_subscriber(k, _on_sample(self.inbox)) for k in listen]
        self._live = session.liveliness().declare_subscriber(
            f"{keys.ROOT}/{run_id}/alive/**", self._on_liveliness, history=True
        )
        # who sends what (the robot a missing message waits on)
        self._owner = {k: self.seekers[i] for i, k in self.path_keys.items()}
        self._owner |= {k: self.seekers[i] for i, k in self.move_keys.items()}
        self._owner |= {k: self.supporters[j] for (j, _), k in self.link_keys.items()}

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        role = str(sample.key_expr).removeprefix(f"{keys.ROOT}/{self.run}/alive/")
        kind = "+" if sample.kind == zenoh.SampleKind.PUT else "-"
        self.inbox.put(f"liveliness{kind}", role.encode())

    def _record(self, key: str, payload: bytes, t: int | None = None) -> None:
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
        """Hello every robot until it answers, then wait for its token (both bounded)."""
        deadline = time.monotonic() + join_timeout_s
        answered: set[str] = set()
        log.info(
            "run %s: waiting for the %s (at most %.0f s)",
            self.run,
            " and the ".join(self.roles),
            join_timeout_s,
        )
        while set(self.roles) - self.alive:
            for role in self.roles:
                if role in answered:
                    continue
                hello = control.encode(control.Hello(self.run, role, self.cfg))
                oks = [
                    reply
                    for reply in self.session.get(
                        keys.hello(self.run, role),
                        payload=hello,
                        timeout=0.5,
                        # every robot answering as ``role``, each reply kept (not merged)
                        target=zenoh.QueryTarget.ALL,
                        consolidation=zenoh.ConsolidationMode.NONE,
                    )
                    if reply.ok is not None and reply.ok.payload.to_bytes() == b"ok"
                ]
                if len(oks) > 1:
                    raise DuplicateRobot(
                        f"{len(oks)} robots answered as {role} of run {self.run!r}; start each "
                        f"robot once, with its own --index"
                    )
                if oks:
                    answered.add(role)
                    log.info("run %s: the %s joined", self.run, role)
                    self._record(keys.hello(self.run, role), hello)
            self._drain_liveliness(0.05)
            if time.monotonic() > deadline:
                missing = sorted(set(self.roles) - self.alive)
                raise JoinTimeout(
                    f"{', '.join(missing)} did not join run {self.run!r} within {join_timeout_s:.0f} s; start "
                    + " and ".join(
                        f"`commap {m.replace('/', ' --index ')} --connect <this world's endpoint>`"
                        for m in missing
                    )
                )

    def _drain_liveliness(self, wait_s: float) -> None:
        try:
            key, payload, _, _ = self.inbox.q.get(timeout=wait_s)
        except queue.Empty:
            return
        self._handle_control(key, payload)

    def _handle_control(self, key: str, payload: bytes) -> bool:
        """Liveliness and abort; True if the message was one of those.

        A token that disappears means the robot is away (frozen, or its link is down), not dead:
        the run waits for it up to the peer timeout (:meth:`_check_peers`)."""
        if key == "liveliness+":
            role = payload.decode()
            self.alive.add(role)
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
            raise PeerLost(f"run {self.run!r} aborted by a robot at tick {self.tick}: {reason}")
        return False

    def _check_peers(self, needed: set[str], silent_s: float) -> None:
        """PeerLost when a robot this tick needs was gone, or silent, longer than the timeout."""
        now = time.monotonic()
        for role in sorted(needed):
            if role in self.gone:
                since, tick = self.gone[role]
                if now - since > self.peer_timeout_s:
                    raise PeerLost(
                        f"the {role} was gone for {now - since:.0f} s (its liveliness token "
                        f"disappeared at tick {tick}; --peer-timeout {self.peer_timeout_s:.0f} s)"
                    )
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
        if kind == "move":
            try:
                mv = control.decode(payload)
            except DecodeError:
                return False  # step() names the bad bytes
            if isinstance(mv, control.Move) and mv.tick < self.tick:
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
        return needed

    def _wait(self, want: set[str], ahead: dict[int, Window]) -> dict[str, bytes]:
        got: dict[str, bytes] = {}
        heard = time.monotonic()  # the last wanted message (or the tick's start)
        resent = heard
        owed = {
            j: {k for (s, _), k in self.link_keys.items() if s == j and k in want} for j in ahead
        }
        while want - set(got):
            now = time.monotonic()
            self._check_peers(self._needed(want - set(got)), now - heard)
            if self.back or now - resent > RESEND_S:
                self.back, resent = False, now
                self._resend()
            try:
                key, payload, t, tag = self.inbox.q.get(timeout=0.25)
            except queue.Empty:
                continue
            if self._handle_control(key, payload):
                continue
            if self._repeat(key, payload, tag, got):
                self.repeats += 1
                continue
            self._record(key, payload, t)
            if key not in want:
                raise DecodeError(
                    f"tick {self.tick}: unexpected message on {key} ({len(payload)} bytes)"
                )
            got[key] = payload
            heard = time.monotonic()
            for j, mine in owed.items():
                if key in mine and mine <= set(got):
                    self._sense_ahead(j, ahead[j])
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
        ahead: dict[int, Window],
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

    def abort(self, reason: str) -> None:
        """Tell the robots the run is over (recorded if the recording still works)."""
        payload = control.encode(control.Abort(reason))
        try:
            self._pub[keys.abort(self.run)].put(payload)
        except Exception:  # the session may already be closing; the abort is best effort
            log.debug("could not publish abort", exc_info=True)
        if self.rec and self.rec.error is None:
            self.rec.record(keys.abort(self.run), payload)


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
) -> WorldResult:
    """Run one distributed episode as the world, in the session ``open_session`` opens; then
    route other runs that use this world's router until they end (:func:`route_others`).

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
    rec = _recorder(record, meta, truth, overwrite) if record else None
    try:
        with open_session() as session:
            token = session.liveliness().declare_token(keys.alive(run_id, "world"))
            robots = ZenohRobots(session, run_id, cfg, rec, pace_s, peer_timeout_s)
            try:
                robots.handshake(join_timeout_s)
                ep = lockstep(scen, cfg, robots)
                reports = robots.finish(ep)
            except BaseException as exn:
                why = "stopped by a signal" if isinstance(exn, KeyboardInterrupt) else str(exn)
                robots.abort(f"world: {why}")
                time.sleep(0.05)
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


def other_runs(session: zenoh.Session, run_id: str) -> set[str]:
    """The runs other than ``run_id`` whose world is on this network (their liveliness tokens)."""
    runs = set()
    for reply in session.liveliness().get(keys.alive("*", "world"), timeout=1.0):
        if reply.ok is not None:
            runs.add(str(reply.ok.key_expr).split("/")[1])
    return runs - {run_id}


def route_others(session: zenoh.Session, run_id: str, say: Callable[[str], None]) -> None:
    """Keep routing while other runs go through this world's router (their robots may use it):
    a shared router must outlive the runs it serves. Only a world that listens routes others."""
    others = other_runs(session, run_id)
    if others:
        say(f"run {run_id} done; still routing run(s) {', '.join(sorted(others))} until they end")
    while others:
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
