"""The world's Zenoh node: the authority (truth, clock, sensing), the router and the recorder.

Start-up (DESIGN.md §5): the world opens in router mode and, until both robots have joined or
``join_timeout`` has passed, queries ``commap/<run>/hello/<role>`` with the Hello (protocol
version + the run's parameters). A robot that answers then declares its subscribers and a
liveliness token; the world starts when it sees the token, so the robot's subscriptions are in
place. Start order does not matter.

Then the same lockstep loop as in-process (:func:`world.episode.lockstep`) runs with
:class:`ZenohRobots`, which publishes the windows and waits for the path, the abstraction and the
move. Everything that crosses is recorded. A robot's liveliness token disappearing, or an abort,
raises :class:`PeerLost` (exit code 2); malformed bytes raise ``DecodeError`` (exit code 1).
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import logging
import queue
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zenoh

from protocol import keys, sim
from protocol.config import RunConfig
from protocol.errors import DecodeError

from .episode import Episode, Exchange, Window, fi_equivalent_bits, lockstep, run_config
from .errors import JoinTimeout, PeerLost
from .mapsource import build_map
from .recorder import Recorder
from .scenario import Scenario

log = logging.getLogger(__name__)
TICK_TIMEOUT_S = 120.0  # a robot silent this long in the middle of a tick is treated as lost
REPORT_TIMEOUT_S = 3.0
STATUS_PERIOD_S = 5.0  # the world logs the tick this often (INFO: what `commap world` prints)


@dataclass
class _Inbox:
    """Messages from the callbacks, in arrival order, for the world's one thread."""

    q: queue.Queue[tuple[str, bytes, int]] = field(default_factory=queue.Queue)

    def put(self, key: str, payload: bytes) -> None:
        self.q.put((key, payload, time.time_ns()))


class ZenohRobots:
    """The :class:`world.episode.Robots` of a distributed run."""

    def __init__(
        self,
        session: zenoh.Session,
        run_id: str,
        cfg: RunConfig,
        recorder: Recorder | None,
        pace_s: float = 0.0,
    ) -> None:
        self.session, self.run, self.cfg, self.rec, self.pace_s = (
            session,
            run_id,
            cfg,
            recorder,
            pace_s,
        )
        self.sensed_ahead = -1  # the tick whose Supporter Sense is already out
        self.roles = ("seeker",) if cfg.mode == "u" else ("seeker", "supporter")
        self.inbox = _Inbox()
        self.alive: set[str] = set()
        self.reports: dict[str, dict[str, int]] = {}
        self.tick = -1
        self._status_at = time.monotonic() + STATUS_PERIOD_S
        block = zenoh.CongestionControl.BLOCK
        self._pub = {
            k: session.declare_publisher(k, congestion_control=block)
            for k in [keys.sense(run_id, r) for r in self.roles]
            + [keys.end(run_id), keys.abort(run_id)]
        }
        listen = [
            keys.path(run_id),
            keys.abstraction(run_id),
            keys.move(run_id),
            keys.abort(run_id),
        ]
        listen += [keys.report(run_id, r) for r in self.roles]
        self._subs = [
            session.declare_subscriber(
                k, lambda s: self.inbox.put(str(s.key_expr), s.payload.to_bytes())
            )
            for k in listen
        ]
        self._live = session.liveliness().declare_subscriber(
            f"{keys.ROOT}/{run_id}/alive/*", self._on_liveliness, history=True
        )

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        role = str(sample.key_expr).rsplit("/", 1)[-1]
        kind = "+" if sample.kind == zenoh.SampleKind.PUT else "-"
        self.inbox.put(f"liveliness{kind}", role.encode())

    def _publish(self, key: str, payload: bytes) -> None:
        if self.rec:
            self.rec.record(key, payload)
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
                hello = sim.encode(sim.Hello(self.run, role, self.cfg))
                for reply in self.session.get(
                    keys.hello(self.run, role), payload=hello, timeout=0.5
                ):
                    if reply.ok is not None and reply.ok.payload.to_bytes() == b"ok":
                        answered.add(role)
                        log.info("run %s: the %s joined", self.run, role)
                        if self.rec:
                            self.rec.record(keys.hello(self.run, role), hello)
            self._drain_liveliness(0.05)
            if time.monotonic() > deadline:
                missing = sorted(set(self.roles) - self.alive)
                raise JoinTimeout(
                    f"{', '.join(missing)} did not join run {self.run!r} within {join_timeout_s:.0f} s; start "
                    + " and ".join(
                        f"`commap {m} --connect <this world's endpoint>`" for m in missing
                    )
                )

    def _drain_liveliness(self, wait_s: float) -> None:
        try:
            key, payload, _ = self.inbox.q.get(timeout=wait_s)
        except queue.Empty:
            return
        self._handle_control(key, payload)

    def _handle_control(self, key: str, payload: bytes) -> bool:
        """Liveliness and abort; True if the message was one of those."""
        if key == "liveliness+":
            self.alive.add(payload.decode())
            return True
        if key == "liveliness-":
            role = payload.decode()
            self.alive.discard(role)
            if role in self.roles:
                raise PeerLost(
                    f"the {role} left run {self.run!r} (its liveliness token disappeared) at tick {self.tick}"
                )
            return True
        if key == keys.abort(self.run):
            if self.rec:
                self.rec.record(key, payload)
            try:
                reason = str(sim.decode(payload))
            except DecodeError:
                reason = repr(payload[:80])
            raise PeerLost(f"run {self.run!r} aborted by a robot at tick {self.tick}: {reason}")
        return False

    # ---- the lockstep exchange -----------------------------------------------------------

    def _wait(self, want: set[str], ahead: Window | None) -> dict[str, bytes]:
        got: dict[str, bytes] = {}
        deadline = time.monotonic() + TICK_TIMEOUT_S
        while want - set(got):
            left = deadline - time.monotonic()
            if left <= 0:
                raise PeerLost(
                    f"tick {self.tick}: no {', '.join(sorted(want - set(got)))} within {TICK_TIMEOUT_S:.0f} s"
                )
            try:
                key, payload, t = self.inbox.q.get(timeout=min(left, 1.0))
            except queue.Empty:
                continue
            if self._handle_control(key, payload):
                continue
            if self.rec:
                self.rec.record(key, payload, t)
            if key not in want or key in got:
                raise DecodeError(
                    f"tick {self.tick}: unexpected message on {key} ({len(payload)} bytes)"
                )
            got[key] = payload
            if key == keys.abstraction(self.run) and ahead is not None:
                self._sense_ahead(ahead)
        return got

    def _sense_ahead(self, ahead: Window) -> None:
        """Send the Supporter its Sense of the next tick now that it has answered this one.

        Its window depends on its route alone, so sending it now instead of after the Seeker's
        move changes no result, and gives the Supporter the Seeker's decode, move and planning
        time to speculate on the next tick (``SupporterAgent.speculate``). The loop offers it
        only for a tick that surely comes (:func:`world.episode.sense_ahead`).
        """
        nxt = self.tick + 1
        self._publish(
            keys.sense(self.run, "supporter"),
            sim.encode(sim.Sense(nxt, ahead.pos, tuple(ahead.values))),
        )
        self.sensed_ahead = nxt

    def step(
        self, tick: int, seeker: Window, supporter: Window | None, ahead: Window | None = None
    ) -> Exchange:
        t0 = time.monotonic()
        self.tick = tick
        if t0 >= self._status_at:
            self._status_at = t0 + STATUS_PERIOD_S
            log.info("run %s: tick %d", self.run, tick)
        self._publish(
            keys.sense(self.run, "seeker"),
            sim.encode(sim.Sense(tick, seeker.pos, tuple(seeker.values))),
        )
        want = {keys.move(self.run)}
        if supporter is not None:
            if self.sensed_ahead != tick:
                self._publish(
                    keys.sense(self.run, "supporter"),
                    sim.encode(sim.Sense(tick, supporter.pos, tuple(supporter.values))),
                )
            want |= {keys.path(self.run), keys.abstraction(self.run)}
        got = self._wait(want, ahead)
        try:
            mv = sim.decode(got[keys.move(self.run)])
        except DecodeError as exn:
            raise DecodeError(f"tick {tick}: {keys.move(self.run)}: {exn}") from None
        if not isinstance(mv, sim.Move) or mv.tick != tick:
            raise DecodeError(
                f"tick {tick}: expected the Move of tick {tick} on {keys.move(self.run)}, got {mv}"
            )
        if self.pace_s > 0:
            time.sleep(max(0.0, self.pace_s - (time.monotonic() - t0)))
        return Exchange(got.get(keys.path(self.run)), got.get(keys.abstraction(self.run)), mv.move)

    def finish(self, ep: Episode) -> dict[str, dict[str, int]]:
        """Tell the robots the episode ended and collect their TCP reports (bounded)."""
        self._publish(
            keys.end(self.run),
            sim.encode(sim.End(max(ep.steps - 1, 0), ep.reached, ep.steps, ep.cost)),
        )
        deadline = time.monotonic() + REPORT_TIMEOUT_S
        while set(self.roles) - set(self.reports) and time.monotonic() < deadline:
            try:
                key, payload, t = self.inbox.q.get(timeout=0.1)
            except queue.Empty:
                continue
            if key.startswith("liveliness") or key == keys.abort(self.run):
                continue  # robots leave after the end: not a fault
            if self.rec:
                self.rec.record(key, payload, t)
            msg = sim.decode(payload)
            if isinstance(msg, sim.Report):
                self.reports[msg.role] = msg.tcp
        return self.reports

    def abort(self, reason: str) -> None:
        try:
            self._publish(keys.abort(self.run), sim.encode(sim.Abort(reason)))
        except Exception:  # the session may already be closing; the abort is best effort
            log.debug("could not publish abort", exc_info=True)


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
    conf: zenoh.Config,
    run_id: str,
    record: str | None,
    pace_s: float = 0.0,
    join_timeout_s: float = 30.0,
    overwrite: bool = False,
) -> WorldResult:
    """Run one distributed episode as the world; raises PeerLost / JoinTimeout / DecodeError."""
    cfg = run_config(scen, mode)
    truth = np.asarray(build_map(scen.map))
    meta = {
        "run_id": run_id,
        "mode": mode,
        "protocol_version": str(sim.PROTOCOL_VERSION),
        "scenario": json.dumps(dataclasses.asdict(scen)),
        "commap": _version("commap"),
        "eclipse-zenoh": _version("eclipse-zenoh"),
        "mcap": _version("mcap"),
    }
    rec = Recorder(record, meta, truth, overwrite) if record else None
    try:
        with zenoh.open(conf) as session:
            token = session.liveliness().declare_token(keys.alive(run_id, "world"))
            robots = ZenohRobots(session, run_id, cfg, rec, pace_s)
            try:
                robots.handshake(join_timeout_s)
                ep = lockstep(scen, cfg, robots)
                reports = robots.finish(ep)
            except BaseException as exn:
                robots.abort(f"world: {type(exn).__name__}: {exn}")
                time.sleep(0.05)
                raise
            finally:
                token.undeclare()
        fi_bits = fi_equivalent_bits(cfg, ep.trail, ep.messages)
        if rec:
            rec.add_metadata(
                "summary", {**summary_metadata(ep, reports), "fi_equivalent_bits": fi_bits}
            )
        return WorldResult(ep, reports, fi_bits, str(rec.path) if rec else None)
    finally:
        if rec:
            rec.finish()


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"
