"""The Zenoh runtime of a robot: session, handshake, lockstep inbox, liveliness, exit codes.

It runs a sans-IO node (``seeker.node.SeekerNode`` or ``supporter.node.SupporterNode``): the
node says which key suffixes it listens to and returns what to publish. The runtime answers the
world's Hello on ``commap/<run>/hello/<role>`` (any run, unless ``run_id`` is given; the first
world to greet it wins, any other is refused), then declares its subscribers and its liveliness
token, and serves until the End (exit 0), an abort, a signal or the world gone longer than the
peer timeout (exit 2), or an error (exit 1, after publishing an abort). A world not up yet is
waited for (``--join-timeout``), and one that disappears mid-run is waited for too: the client
reconnects on its own, and repeats are answered by the node (docs/protocol.md, "Outages").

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
from typing import Protocol

import zenoh

from protocol import control, keys
from protocol.config import RunConfig
from protocol.errors import DecodeError, ProtocolError

from ..threads import bit_identity_warning
from .net import DEFAULT_PEER_TIMEOUT_S, connect_client
from .tcpstats import tcp_counters

log = logging.getLogger(__name__)
EXIT_OK, EXIT_ERROR, EXIT_PEER_LOST = 0, 1, 2
IDLE_TIMEOUT_S = 300.0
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
    index: int = 0,
) -> int:
    """Serve one run as robot ``index`` of ``role``; returns the process exit code (raises
    NetError at start-up).

    Robot 0 answers the Hello of a pair (``hello/<role>``) and of a team (``hello/<role>/0``);
    robot I > 0 only a team's (``hello/<role>/I``). The Hello names the robot it is for, so the
    name the robot then uses everywhere (keys, reports, its token) is the world's."""
    events: queue.Queue[tuple[str, object]] = queue.Queue()
    inbox = Inbox(events)
    taken = threading.Event()  # a world's hello was accepted: any other world is refused
    names = (role, f"{role}/0") if index == 0 else (f"{role}/{index}",)
    label = f"{role} {index}" if index else role

    def on_hello(query: zenoh.Query) -> None:
        try:
            hello = control.decode(query.payload.to_bytes() if query.payload is not None else b"")
            if not isinstance(hello, control.Hello) or hello.role not in names:
                raise DecodeError(f"expected a Hello for {' or '.join(names)}, got {hello}")
        except DecodeError as exn:
            query.reply_err(str(exn).encode())
            log.warning("refused a hello: %s", exn)
            return
        if taken.is_set():
            query.reply_err(f"the {role} already serves another run".encode())
            return
        taken.set()
        query.reply(str(query.key_expr), b"ok")
        events.put(("hello", hello))

    deadline = time.monotonic() + join_timeout_s
    with connect_client(conf, role, endpoint, join_timeout_s) as session:
        queryables = [
            session.declare_queryable(keys.hello(run_id or "*", n), on_hello) for n in names
        ]
        try:
            _, hello = events.get(timeout=max(0.1, deadline - time.monotonic()))
        except queue.Empty:
            _say(
                f"commap {label}: no world said hello within {join_timeout_s:.0f} s; start "
                f"`commap world` (with --listen {endpoint}) or check --connect and --run-id"
                + (f" (and that the world's scenario has a {role} {index})" if index else "")
            )
            return EXIT_ERROR
        finally:
            for q in queryables:
                q.undeclare()
        assert isinstance(hello, control.Hello)
        run, role = hello.run_id, hello.role  # the robot's name in this run
        log.info("joined run %s (mode %s)", run, hello.config.mode.upper())
        if (why := bit_identity_warning()) is not None:
            log.warning("%s", why)
        node = make_node(hello.config)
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
            pubs[key] = session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK
            )

        def forward(suffix: str) -> Callable[[zenoh.Sample], None]:
            return lambda sample: events.put((suffix, sample.payload.to_bytes()))

        inbox.channels = [
            (
                suffix,
                session.declare_subscriber(
                    f"{keys.ROOT}/{run}/{suffix}", zenoh.handlers.FifoChannel(CHANNEL_CAPACITY)
                ),
            )
            for suffix in node.inputs
        ]
        subs = [sub for _, sub in inbox.channels] + [
            session.declare_subscriber(f"{keys.ROOT}/{run}/{suffix}", forward(suffix))
            for suffix in ("end", "abort")
        ]
        world = session.liveliness().declare_subscriber(
            keys.alive(run, "world"),
            lambda s: events.put(
                ("world-" + ("up" if s.kind == zenoh.SampleKind.PUT else "down"), b"")
            ),
            history=True,
        )
        token = session.liveliness().declare_token(keys.alive(run, role))
        try:
            return _serve(role, node, inbox, publish, peer_timeout_s)
        except KeyboardInterrupt:
            _say(f"commap {role}: stopped by a signal; the run is aborted")
            _exit_within(SIGNAL_EXIT_S, EXIT_PEER_LOST)
            _abort(publish, f"{role}: stopped by a signal")
            return EXIT_PEER_LOST
        finally:
            token.undeclare()
            world.undeclare()
            for s in subs:
                s.undeclare()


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


def _serve(
    role: str,
    node: Node,
    inbox: Inbox,
    publish: Publish,
    peer_timeout_s: float = DEFAULT_PEER_TIMEOUT_S,
) -> int:
    """Serve the node until the End (0), an abort or a world gone too long (2), an error (1).

    The world's token disappearing means it is away (frozen, or its link is down): the robot goes
    on waiting, and gives up when it has been away ``peer_timeout_s``. Silence with the world's
    token present is bounded by ``silence_s``: the world itself gives up on a silent peer after
    its own peer timeout, so this is only reached if the world is wedged."""
    last = time.monotonic()
    silence_s = max(IDLE_TIMEOUT_S, 2 * peer_timeout_s + 10)
    gone_since: float | None = None
    while True:
        try:
            got = inbox.next(node.idle, 1.0)
        except Exception as exn:  # a bug in the node's idle work: abort the run cleanly
            log.exception("the node's idle work failed")
            return _abort(publish, f"{role}: idle work: {exn}")
        now = time.monotonic()
        if gone_since is not None and now - gone_since > peer_timeout_s:
            _say(
                f"commap {role}: the world was gone for {now - gone_since:.0f} s "
                f"(over --peer-timeout {peer_timeout_s:.0f} s); stopping"
            )
            return EXIT_PEER_LOST
        if got is None:
            if now - last > silence_s:
                _say(f"commap {role}: nothing from the world for {silence_s:.0f} s; giving up")
                return EXIT_PEER_LOST
            continue
        topic, payload, tick = got
        last = now
        if topic in ("hello", "world-up"):
            if topic == "world-up" and gone_since is not None:
                log.info("the world is back after %.1f s", now - gone_since)
            gone_since = None if topic == "world-up" else gone_since
            continue
        if topic == "world-down":
            gone_since = gone_since or now
            log.info("the world's token disappeared: waiting up to %.0f s", peer_timeout_s)
            continue
        if not isinstance(payload, bytes):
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
