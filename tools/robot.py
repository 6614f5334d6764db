"""The Zenoh runtime of a robot: session, handshake, lockstep inbox, liveliness, exit codes.

It runs a sans-IO node (``seeker.node.SeekerNode`` or ``supporter.node.SupporterNode``): the
node says which key suffixes it listens to and returns what to publish. The runtime answers the
world's Hello on ``commap/<run>/hello/<role>`` (any run, unless ``run_id`` is given), then
declares its subscribers and its liveliness token, and serves until the End (exit 0), an abort
or the world's disappearance (exit 2), or an error (exit 1, after publishing an abort).
"""

from __future__ import annotations

import logging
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


class Node(Protocol):
    role: str
    inputs: tuple[str, ...]

    def on_message(self, topic: str, payload: bytes) -> list[tuple[str, bytes]]: ...


def run_robot(
    role: str,
    make_node: Callable[[RunConfig], Node],
    conf: zenoh.Config,
    run_id: str | None,
    join_timeout_s: float,
) -> int:
    """Serve one run as ``role``; returns the process exit code."""
    inbox: queue.Queue[tuple[str, object]] = queue.Queue()

    def on_hello(query: zenoh.Query) -> None:
        try:
            hello = sim.decode(query.payload.to_bytes() if query.payload is not None else b"")
            if not isinstance(hello, sim.Hello) or hello.role != role:
                raise DecodeError(f"expected a Hello for the {role}, got {hello}")
        except DecodeError as exn:
            query.reply_err(str(exn).encode())
            inbox.put(("bad-hello", str(exn)))
            return
        query.reply(str(query.key_expr), b"ok")
        inbox.put(("hello", hello))

    with zenoh.open(conf) as session:
        selector = keys.hello(run_id or "*", role)
        queryable = session.declare_queryable(selector, on_hello)
        try:
            kind, hello = inbox.get(timeout=join_timeout_s)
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
            return lambda sample: inbox.put((suffix, sample.payload.to_bytes()))

        subs = [
            session.declare_subscriber(f"{keys.ROOT}/{run}/{suffix}", forward(suffix))
            for suffix in (*node.inputs, "end", "abort")
        ]
        world = session.liveliness().declare_subscriber(
            keys.alive(run, "world"),
            lambda s: inbox.put(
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
    inbox: queue.Queue[tuple[str, object]],
    publish: Callable[[str, bytes], None],
) -> int:
    last = time.monotonic()
    while True:
        try:
            topic, payload = inbox.get(timeout=1.0)
        except queue.Empty:
            if time.monotonic() - last > IDLE_TIMEOUT_S:
                print(
                    f"commap {role}: nothing from the world for {IDLE_TIMEOUT_S:.0f} s; giving up",
                    flush=True,
                )
                return EXIT_PEER_LOST
            continue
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
            publish(f"report/{role}", sim.encode(sim.Report(role, tcp_counters())))
            time.sleep(0.05)  # let the report leave before the session closes
            return EXIT_OK
        try:
            for suffix, out in node.on_message(topic, payload):
                publish(suffix, out)
        except ProtocolError as exn:
            print(f"commap {role}: error: {topic}: {exn}", flush=True)
            publish("abort", sim.encode(sim.Abort(f"{role}: {topic}: {exn}")))
            time.sleep(0.05)
            return EXIT_ERROR
        except Exception as exn:  # a bug or an inconsistent peer: abort the run cleanly
            log.exception("node failed on %s", topic)
            publish("abort", sim.encode(sim.Abort(f"{role}: {type(exn).__name__}: {exn}")))
            time.sleep(0.05)
            return EXIT_ERROR


def _reason(payload: bytes) -> str:
    try:
        m = sim.decode(payload)
        return m.reason if isinstance(m, sim.Abort) else str(m)
    except DecodeError:
        return repr(payload[:80])
