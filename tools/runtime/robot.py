"""The Zenoh runtime of a robot: session, handshake, lockstep inbox, liveliness, exit codes.

It runs a sans-IO node (``seeker.node.SeekerNode`` or ``supporter.node.SupporterNode``): the
node says which key suffixes it listens to and returns what to publish. The runtime answers the
world's Hello on ``commap/<run>/hello/<role>`` (any run, unless ``run_id`` is given), then
declares its subscribers and its liveliness token, and serves until the End (exit 0), an abort
or the world's disappearance (exit 2), or an error (exit 1, after publishing an abort).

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
import time
from collections.abc import Callable
from typing import Protocol

import zenoh

from protocol import keys, sim
from protocol.config import RunConfig
from protocol.errors import DecodeError, ProtocolError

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

    def on_message(self, topic: str, payload: bytes) -> list[tuple[str, bytes]]: ...

    def idle(self) -> bool:
        """One bounded unit of optional work while the inbox is empty; False when none is left."""
        ...


class Inbox:
    """A robot's messages: the node's inputs in Zenoh FIFO channels, the rest (end, abort, the
    world's liveliness) put in a queue by callbacks. Both are polled (module docstring)."""

    def __init__(self, control: queue.Queue[tuple[str, object]]) -> None:
        self.control = control
        self.channels: list[tuple[str, zenoh.Subscriber]] = []

    def next(self, idle: Callable[[], bool], timeout_s: float) -> tuple[str, object] | None:
        """The next message, doing ``idle`` work while there is none; None after ``timeout_s``."""
        now = time.monotonic()
        spin_until, give_up = now + SPIN_S, now + timeout_s
        while True:
            try:
                return self.control.get_nowait()
            except queue.Empty:
                pass
            for suffix, channel in self.channels:
                sample = channel.try_recv()
                if sample is not None:
                    return suffix, sample.payload.to_bytes()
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


def run_robot(
    role: str,
    make_node: Callable[[RunConfig], Node],
    conf: zenoh.Config,
    run_id: str | None,
    join_timeout_s: float,
) -> int:
    """Serve one run as ``role``; returns the process exit code."""
    control: queue.Queue[tuple[str, object]] = queue.Queue()
    inbox = Inbox(control)

    def on_hello(query: zenoh.Query) -> None:
        try:
            hello = sim.decode(query.payload.to_bytes() if query.payload is not None else b"")
            if not isinstance(hello, sim.Hello) or hello.role != role:
                raise DecodeError(f"expected a Hello for the {role}, got {hello}")
        except DecodeError as exn:
            query.reply_err(str(exn).encode())
            control.put(("bad-hello", str(exn)))
            return
        query.reply(str(query.key_expr), b"ok")
        control.put(("hello", hello))

    with zenoh.open(conf) as session:
        selector = keys.hello(run_id or "*", role)
        queryable = session.declare_queryable(selector, on_hello)
        try:
            kind, hello = control.get(timeout=join_timeout_s)
        except queue.Empty:
            print(
                f"commap {role}: no world said hello within {join_timeout_s:.0f} s; start `commap world` "
                "and check --connect",
                flush=True,
            )
            return EXIT_ERROR
        queryable.undeclare()
        if kind != "hello" or not isinstance(hello, sim.Hello):
            print(f"commap {role}: the world's hello was invalid: {hello}", flush=True)
            return EXIT_ERROR
        run = hello.run_id
        log.info("joined run %s (mode %s)", run, hello.config.mode.upper())
        node = make_node(hello.config)
        pubs: dict[str, zenoh.Publisher] = {}

        def publish(suffix: str, payload: bytes) -> None:
            key = f"{keys.ROOT}/{run}/{suffix}"
            if key not in pubs:
                pubs[key] = session.declare_publisher(
                    key, congestion_control=zenoh.CongestionControl.BLOCK
                )
            pubs[key].put(payload)

        for suffix in ("abort", f"report/{role}", *("path", "abstraction", "move")):
            key = f"{keys.ROOT}/{run}/{suffix}"
            pubs[key] = session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK
            )

        def forward(suffix: str) -> Callable[[zenoh.Sample], None]:
            return lambda sample: control.put((suffix, sample.payload.to_bytes()))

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
            lambda s: control.put(
                ("world-" + ("up" if s.kind == zenoh.SampleKind.PUT else "down"), b"")
            ),
            history=True,
        )
        token = session.liveliness().declare_token(keys.alive(run, role))
        try:
            return _serve(role, node, inbox, publish)
        finally:
            token.undeclare()
            world.undeclare()
            for s in subs:
                s.undeclare()


def _serve(
    role: str,
    node: Node,
    inbox: Inbox,
    publish: Callable[[str, bytes], None],
) -> int:
    last = time.monotonic()
    while True:
        try:
            got = inbox.next(node.idle, 1.0)
        except Exception as exn:  # a bug in the node's idle work: abort the run cleanly
            log.exception("the node's idle work failed")
            return _abort(publish, f"{role}: idle work: {type(exn).__name__}: {exn}")
        if got is None:
            if time.monotonic() - last > IDLE_TIMEOUT_S:
                print(
                    f"commap {role}: nothing from the world for {IDLE_TIMEOUT_S:.0f} s; giving up",
                    flush=True,
                )
                return EXIT_PEER_LOST
            continue
        topic, payload = got
        last = time.monotonic()
        assert isinstance(payload, bytes)
        if topic == "world-up":
            continue
        if topic == "world-down":
            print(f"commap {role}: the world left (liveliness token gone); stopping", flush=True)
            return EXIT_PEER_LOST
        if topic == "abort":
            print(f"commap {role}: run aborted: {_reason(payload)}", flush=True)
            return EXIT_PEER_LOST
        if topic == "end":
            log.info("the run ended: %s", _ending(payload))
            publish(f"report/{role}", sim.encode(sim.Report(role, tcp_counters())))
            time.sleep(0.05)  # let the report leave before the session closes
            return EXIT_OK
        try:
            for suffix, out in node.on_message(topic, payload):
                publish(suffix, out)
        except ProtocolError as exn:
            print(f"commap {role}: error: {topic}: {exn}", flush=True)
            return _abort(publish, f"{role}: {topic}: {exn}")
        except Exception as exn:  # a bug or an inconsistent peer: abort the run cleanly
            log.exception("node failed on %s", topic)
            return _abort(publish, f"{role}: {type(exn).__name__}: {exn}")


def _abort(publish: Callable[[str, bytes], None], reason: str) -> int:
    """Tell every process the run is over (the world records why), then exit 1."""
    publish("abort", sim.encode(sim.Abort(reason)))
    time.sleep(0.05)  # let the abort leave before the session closes
    return EXIT_ERROR


def _ending(payload: bytes) -> str:
    try:
        m = sim.decode(payload)
    except DecodeError:
        return repr(payload[:80])
    if not isinstance(m, sim.End):
        return str(m)
    how = "reached the goal" if m.reached else "stopped at the step cap"
    return f"{how} in {m.steps} steps, cost {m.cost:.3f}"


def _reason(payload: bytes) -> str:
    try:
        m = sim.decode(payload)
        return m.reason if isinstance(m, sim.Abort) else str(m)
    except DecodeError:
        return repr(payload[:80])
