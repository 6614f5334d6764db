"""The Zenoh runtime of a robot: session, handshake, lockstep inbox, liveliness, exit codes.

It runs a sans-IO node (``seeker.node.SeekerNode`` or ``supporter.node.SupporterNode``): the
node says which key suffixes it listens to and returns what to publish. The runtime answers the
world's Hello on ``commap/<run>/hello/<role>`` (any run, unless ``run_id`` is given; the first
world to greet it wins, any other is refused and said: :mod:`.greeting`), declares its
``joined`` token, waits for its kernels (loading since the process started: :mod:`.kernels`),
makes its node, then declares its subscribers and its ``alive`` token, and serves until the End
(exit 0), an abort, a signal or the world silent longer than the peer timeout (exit 2), or an
error (exit 1, after publishing an abort). A world not up yet is waited for
(``--join-timeout``); one that is away mid-run is waited for up to the peer timeout from its
last sign of life: the client reconnects on its own, and repeats are answered by the node
(docs/protocol.md, "Outages"; docs/running.md, "Timeouts").

The lockstep inputs are read by polling (:class:`Inbox`): Zenoh's own threads put them in FIFO
channels without taking Python's GIL, so the robot sees a message within microseconds even
while it is doing the node's idle work (the Supporter's speculation) between two polls. After
each message, and after idle work ends, it polls for ``SPIN_S`` without sleeping, calling
``sched_yield`` between polls so that any runnable thread on its CPU (the router's, the other
robot's) goes first: longer than any wait inside a tick, so no wake-up of a halted CPU is on
the tick's critical path. Then it sleeps ``POLL_S`` between polls. The cost is a core kept busy
per robot while a run is going; docs/performance.md has the figures.
"""

from __future__ import annotations

import logging
import os
import queue
import sys
import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

import zenoh

from protocol import control, keys
from protocol.config import RunConfig
from protocol.errors import DecodeError, ProtocolError

from ..threads import bit_identity_warning
from . import kernels
from .greeting import Greeter, WorldProbe
from .net import DEFAULT_PEER_TIMEOUT_S, connect_client
from .tcpstats import tcp_counters

log = logging.getLogger(__name__)
EXIT_OK, EXIT_ERROR, EXIT_PEER_LOST = 0, 1, 2
SPIN_S = 0.05  # after each message, poll (yielding the CPU) without sleeping this long
POLL_S = 0.001  # then sleep this long between polls
CHANNEL_CAPACITY = 64  # lockstep keeps a few messages in flight; the node refuses more


class Node(Protocol):
    role: str
    inputs: tuple[str, ...]
    out_tick: int  # the tick of what on_message returned last (tags paths and abstractions)

    def on_message(
        self, topic: str, payload: bytes, tick: int | None = None
    ) -> list[tuple[str, bytes]]: ...

    def idle(self) -> bool:
        """One bounded unit of optional work while the inbox is empty; False when none is left."""
        ...


Message = tuple[str, object, "int | None"]  # key suffix or control kind, payload, tick tag


class Inbox:
    """A robot's messages: the node's inputs in Zenoh FIFO channels, the rest (end, abort, the
    world's liveliness) put in a queue by callbacks. Both are polled (module docstring)."""

    def __init__(self, events: queue.Queue[tuple[str, object]]) -> None:
        self.events = events
        self.channels: list[tuple[str, zenoh.Subscriber]] = []

    def next(self, idle: Callable[[], bool], timeout_s: float) -> Message | None:
        """The next message, doing ``idle`` work while there is none; None after ``timeout_s``."""
        now = time.monotonic()
        spin_until, give_up = now + SPIN_S, now + timeout_s
        while True:
            try:
                kind, obj = self.events.get_nowait()
                return kind, obj, None
            except queue.Empty:
                pass
            for suffix, channel in self.channels:
                sample = channel.try_recv()
                if sample is not None:
                    tag = getattr(sample, "attachment", None)
                    tick = keys.read_tick_tag(None if tag is None else tag.to_bytes())
                    return suffix, sample.payload.to_bytes(), tick
            if idle():
                spin_until = time.monotonic() + SPIN_S  # the spin starts when the work ends
                continue
            now = time.monotonic()
            if now >= give_up:
                return None
            if now < spin_until:
                os.sched_yield()  # anything runnable here goes first; the CPU never idles
            else:
                time.sleep(POLL_S)


Publish = Callable[[str, bytes, "int | None"], None]


def run_robot(
    role: str,
    make_node: Callable[[RunConfig], Node],
    conf: zenoh.Config,
    endpoint: str,
    run_id: str | None,
    join_timeout_s: float,
    peer_timeout_s: float = DEFAULT_PEER_TIMEOUT_S,
    warm: kernels.Warmup | None = None,
    index: int = 0,
) -> int:
    """Serve one run as robot ``index`` of ``role``; returns the process exit code (raises
    NetError at start-up).

    ``warm`` is the role's kernels loading since the process started (:mod:`.kernels`); the
    robot waits for it after it has answered the hello, before it makes its node. Robot 0
    answers the Hello of a pair (``hello/<role>``) and of a team (``hello/<role>/0``); robot
    I > 0 only a team's (``hello/<role>/I``). The Hello names the robot it is for, so the name
    the robot then uses everywhere (keys, reports, its tokens) is the world's."""
    warm = warm or kernels.start(role)
    events: queue.Queue[tuple[str, object]] = queue.Queue()
    inbox = Inbox(events)
    names = (role, f"{role}/0") if index == 0 else (f"{role}/{index}",)
    greeter = Greeter(role, run_id, events, _say, names)
    deadline = time.monotonic() + join_timeout_s
    session = connect_client(conf, role, endpoint, join_timeout_s)
    undeclare: list[Any] = []
    code = EXIT_ERROR
    try:
        queryables = [session.declare_queryable(s, greeter.on_query) for s in greeter.selectors]
        aborts = session.declare_subscriber(keys.abort(run_id or "*"), greeter.on_abort)
        undeclare += [aborts, *queryables]
        try:
            kind, first = events.get(timeout=max(0.1, deadline - time.monotonic()))
        except queue.Empty:
            _say(
                f"commap {role}: no world said hello within {join_timeout_s:.0f} s; start "
                f"`commap world` (with --listen {endpoint}) or check --connect and --run-id"
                + (f" (and that the world's scenario has a {role} {index})" if index else "")
            )
            return EXIT_ERROR
        run = str(greeter.run)
        if kind == "abort" and isinstance(first, bytes):
            _say(f"commap {role}: run {run} aborted before it started: {_reason(first)}")
            code = EXIT_PEER_LOST
            return code
        assert isinstance(first, control.Hello)
        role = first.role  # the robot's name in this run (seeker/1 in a team)
        undeclare.append(session.liveliness().declare_token(keys.joined(run, role)))
        log.info("joined run %s (mode %s)", run, first.config.mode.upper())
        if (why := bit_identity_warning()) is not None:
            log.warning("%s", why)
        try:
            if (lost := _set_up(role, warm, events, greeter, peer_timeout_s)) is not None:
                code = lost
                return code
            node = make_node(first.config)
        except KeyboardInterrupt:  # the world is waiting for this robot: tell it now
            _say(f"commap {role}: stopped by a signal; the run is aborted")
            code = EXIT_PEER_LOST
            reason = control.Abort(f"{role}: stopped by a signal while setting up")
            session.put(keys.abort(run), control.encode(reason))
            time.sleep(0.05)  # let the abort leave before the session closes
            return code
        code = _run(role, run, node, session, inbox, greeter, peer_timeout_s, undeclare)
        return code
    finally:
        _close(session, undeclare, code)


def _close(session: zenoh.Session, undeclare: list[Any], code: int) -> None:
    """Undeclare and close, bounded: with a world frozen or cut off, Zenoh's close waits for it
    and then raises ("close operation timed out"); a robot that has lost its world exits with
    its code within :data:`SIGNAL_EXIT_S` instead (it records nothing: nothing is lost)."""
    if code == EXIT_PEER_LOST:
        _exit_within(SIGNAL_EXIT_S, code)
    try:
        for thing in reversed(undeclare):
            thing.undeclare()
        session.close()
    except zenoh.ZError as exn:
        log.debug("closing the session: %s", exn)


def _set_up(
    role: str,
    warm: kernels.Warmup,
    events: queue.Queue[tuple[str, object]],
    greeter: Greeter,
    peer_timeout_s: float,
) -> int | None:
    """Wait for the kernels (None), ending at once on the world's abort, or when the world has
    been silent (no repeated hello) longer than the peer timeout (2)."""
    while not warm.wait(0.25):
        try:
            kind, payload = events.get_nowait()
        except queue.Empty:
            kind, payload = "", b""
        if kind == "abort" and isinstance(payload, bytes):
            _say(f"commap {role}: run {greeter.run} aborted before it started: {_reason(payload)}")
            return EXIT_PEER_LOST
        if (quiet := time.monotonic() - greeter.heard) > peer_timeout_s:
            _say(_silent(role, quiet, peer_timeout_s))
            return EXIT_PEER_LOST
    return None


def _run(
    role: str,
    run: str,
    node: Node,
    session: zenoh.Session,
    inbox: Inbox,
    greeter: Greeter,
    peer_timeout_s: float,
    undeclare: list[Any],
) -> int:
    """Declare the run's publishers, subscribers and the alive token, then serve the node."""
    pubs: dict[str, zenoh.Publisher] = {}

    def publish(suffix: str, payload: bytes, tick: int | None = None) -> None:
        key = f"{keys.ROOT}/{run}/{suffix}"
        if key not in pubs:
            pubs[key] = session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK
            )
        if tick is None:
            pubs[key].put(payload)
        else:
            pubs[key].put(payload, attachment=keys.tick_tag(tick))

    for suffix in ("abort", f"report/{role}", *getattr(node, "outputs", ())):
        key = f"{keys.ROOT}/{run}/{suffix}"
        pubs[key] = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
    events = inbox.events
    inbox.channels = [
        (
            suffix,
            session.declare_subscriber(
                f"{keys.ROOT}/{run}/{suffix}", zenoh.handlers.FifoChannel(CHANNEL_CAPACITY)
            ),
        )
        for suffix in node.inputs
    ]
    undeclare += [sub for _, sub in inbox.channels]
    undeclare.append(
        session.declare_subscriber(
            keys.end(run), lambda sample: events.put(("end", sample.payload.to_bytes()))
        )
    )
    undeclare.append(session.liveliness().declare_token(keys.alive(run, role)))
    try:
        return _serve(role, node, inbox, publish, peer_timeout_s, greeter, WorldProbe(session, run))
    except KeyboardInterrupt:
        _say(f"commap {role}: stopped by a signal; the run is aborted")
        _exit_within(SIGNAL_EXIT_S, EXIT_PEER_LOST)
        _abort(publish, f"{role}: stopped by a signal")
        return EXIT_PEER_LOST


# a signal's exception can land inside a Zenoh call and leave the session unable to publish or
# close (seen once in CI: a robot hung after its one line for over 20 s); the shutdown is bounded
SIGNAL_EXIT_S = 3.0


def _exit_within(seconds: float, code: int) -> None:
    """Exit with ``code`` after ``seconds`` if the clean shutdown has not ended the process by
    then (a daemon timer: a shutdown that finishes first exits normally). Robots record nothing,
    so nothing is lost; the world, which records, never takes this path."""

    def force() -> None:
        sys.stderr.flush()
        os._exit(code)

    timer = threading.Timer(seconds, force)
    timer.daemon = True
    timer.start()


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _silent(role: str, quiet_s: float, peer_timeout_s: float) -> str:
    return (
        f"commap {role}: nothing from the world for {quiet_s:.0f} s (over --peer-timeout "
        f"{peer_timeout_s:.0f} s): it ended, or it is frozen or cut off; stopping"
    )


def _serve(
    role: str,
    node: Node,
    inbox: Inbox,
    publish: Publish,
    peer_timeout_s: float,
    greeter: Greeter,
    probe: WorldProbe,
) -> int:
    """Serve the node until the End (0), an abort or a world silent too long (2), an error (1).

    Silence is counted from the world's last sign of life (:mod:`.greeting`): its messages, its
    repeated hellos, its router's answer to the probe. A world silent longer than
    ``peer_timeout_s`` is lost, whatever its token says: a frozen world keeps its token until
    its link's lease (the peer timeout) runs out, so waiting for the token to go and then for
    the timeout again would give it twice the time. A robot that wakes from a freeze longer than
    the timeout stops at once."""
    heard = greeter.heard
    while True:
        try:
            got = inbox.next(node.idle, 1.0)
        except Exception as exn:  # a bug in the node's idle work: abort the run cleanly
            log.exception("the node's idle work failed")
            return _abort(publish, f"{role}: idle work: {exn}")
        now = time.monotonic()
        heard = max(now if got is not None else heard, greeter.heard, probe.answered)
        if now - heard > peer_timeout_s:
            _say(_silent(role, now - heard, peer_timeout_s))
            return EXIT_PEER_LOST
        if got is None:
            probe.maybe_send(heard)
            continue
        topic, payload, tick = got
        if not isinstance(payload, bytes) or topic == "hello":
            continue
        if topic == "abort":
            _say(f"commap {role}: run aborted: {_reason(payload)}")
            return EXIT_PEER_LOST
        if topic == "end":
            log.info("the run ended: %s", _ending(payload))
            publish(f"report/{role}", control.encode(control.Report(role, tcp_counters())), None)
            time.sleep(0.05)  # let the report leave before the session closes
            return EXIT_OK
        try:
            for suffix, out in node.on_message(topic, payload, tick):
                publish(
                    suffix,
                    out,
                    node.out_tick if keys.kind_of(suffix) in keys.TAGGED_TOPICS else None,
                )
        except ProtocolError as exn:
            _say(f"commap {role}: error: {topic}: {exn}")
            return _abort(publish, f"{role}: {topic}: {exn}")
        except Exception as exn:  # a bug or an inconsistent peer: abort the run cleanly
            log.exception("node failed on %s", topic)
            return _abort(publish, f"{role}: {topic}: {exn}")


def _abort(publish: Publish, reason: str) -> int:
    """Tell every process the run is over (the world records why), then exit 1."""
    publish("abort", control.encode(control.Abort(reason)), None)
    time.sleep(0.05)  # let the abort leave before the session closes
    return EXIT_ERROR


def _ending(payload: bytes) -> str:
    try:
        m = control.decode(payload)
    except DecodeError:
        return repr(payload[:80])
    if not isinstance(m, control.End):
        return str(m)
    how = "reached the goal" if m.reached else "stopped at the step cap"
    return f"{how} in {m.steps} steps, cost {m.cost:.3f}"


def _reason(payload: bytes) -> str:
    try:
        m = control.decode(payload)
        return m.reason if isinstance(m, control.Abort) else str(m)
    except DecodeError:
        return repr(payload[:80])
