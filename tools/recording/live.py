"""A run watched live in Foxglove: the views of :mod:`tools.recording.foxglove`, served over the
Foxglove WebSocket protocol by Foxglove's own SDK (``foxglove-sdk``: ``foxglove.start_server``).

``commap world --foxglove [HOST:]PORT`` serves the run as it happens, ``commap replay RUN.mcap
--foxglove [HOST:]PORT`` a recording at its recorded pace. Both send exactly the JSON documents
``commap export`` writes (one conversion: :class:`tools.recording.foxglove.Views`), on one
channel per view topic, with the published schemas (encoding ``jsonschema``).

Why a separate process for the world. The views need the Seeker's estimate, which only a
decode and a replan give (:mod:`tools.recording.views`): work the world's thread must not do,
since the world's tick is the run's clock. The world hands every message it records, as it
records it, to a server process through a pipe that it never waits on
(:class:`tools.recording.feed.Feed`: a
non-blocking write; what the pipe does not take waits in memory, at most
:data:`MAX_BACKLOG_BYTES`, after which the live view is dropped with one line and the run goes
on). The server process runs at the lowest CPU priority (:func:`lowest_priority`: a session of
its own at nice :data:`NICE`, Linux ``SCHED_IDLE`` inside), so on a busy machine it falls behind
rather than slowing the robots, and catches up when they wait; once the run is over (the world
sends SIGUSR1) it shows the rest at an ordinary priority.

Clients are never waited for either: the SDK keeps at most :data:`BACKLOG_MESSAGES` outgoing
messages per client and drops the oldest when a client does not read (the SDK disconnects a
client whose control-plane queue, as large, fills). The true map and the Supporter's route are sent
once; a client that subscribes later is sent them again (:data:`~tools.recording.foxglove.LATCHED`).

The server binds loopback unless told otherwise (``--foxglove 0.0.0.0:8765``), and then says in
one line that anyone who reaches the port can watch the run (there is no authentication).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable
from types import SimpleNamespace
from typing import Any

import msgpack
import numpy as np
import numpy.typing as npt

from protocol import control
from protocol.errors import ProtocolError
from protocol.keys import encoding_of

from .feed import LiveError
from .foxglove import LATCHED, SCHEMA_FILES, TOPICS, View, Views, encode, schema
from .model import Msg, Recording, RecordingError
from .views import LiveRun, Placement, ViewStream, placement_of

log = logging.getLogger(__name__)

# per client (the SDK's message_backlog_size, its default): the oldest dropped when full. A
# server that fell behind on a busy machine sends in bursts when it catches up; 1024 messages
# (170 ticks) of a 64² run is about 45 MB per client at worst
BACKLOG_MESSAGES = 1024
LINGER_S = 2.0  # after the last view, before the server stops (clients get what is queued)
GAP_S = 0.002  # between two views: 500 a second (a 64² run live sends ~6 per tick)
NICE = 19
SETTLE_S = 0.5  # after a client's first subscription, for the others it makes at once
MAX_FRAME_BYTES = 64 << 20  # one message from the world (a true map of 2048² float64 is 32 MiB)


class Server:
    """Foxglove's WebSocket server with one JSON channel per view topic."""

    def __init__(self, host: str, port: int, name: str = "commap") -> None:
        import foxglove

        self._lock = threading.Lock()
        self.latched: dict[str, tuple[int, bytes]] = {}
        self.subscribed = threading.Event()  # some client has subscribed to some topic
        self._next = 0.0  # when the next view may go (GAP_S)
        self.ctx = ctx = foxglove.Context()  # the channels close when their context goes
        self.channels = {
            topic: foxglove.Channel(
                topic,
                schema=foxglove.Schema(name=kind, encoding="jsonschema", data=schema(kind)),
                message_encoding="json",
                context=ctx,
            )
            for topic, kind in TOPICS.items()
        }
        assert set(TOPICS.values()) <= set(SCHEMA_FILES)
        try:
            self.ws = foxglove.start_server(
                name=name,
                host=host,
                port=port,
                context=ctx,
                server_listener=_listener(self),
                message_backlog_size=BACKLOG_MESSAGES,
            )
        except RuntimeError as exn:
            why = str(exn).removeprefix("FoxgloveError: ")
            raise LiveError(
                f"cannot serve the Foxglove live view on {host}:{port}: {why}; choose another "
                "port (--foxglove PORT, 0 for any free one)"
            ) from None
        self.host = host
        self.port = int(self.ws.port)

    def log(self, topic: str, log_time: int, data: bytes) -> None:
        with self._lock:
            if topic in LATCHED:
                self.latched[topic] = (log_time, data)
            self.channels[topic].log(data, log_time=log_time)

    def send(self, views: Iterable[View]) -> int:
        """Log each view; at most one per :data:`GAP_S` (a server that fell behind catches up
        at a pace a client can read, instead of in a burst the SDK would partly drop)."""
        n = 0
        for topic, t, doc in views:
            wait = self._next - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            self.log(topic, t, encode(doc))
            self._next = time.monotonic() + GAP_S
            n += 1
        return n

    def resend_latched(self, topic: str) -> None:
        with self._lock:
            held = self.latched.get(topic)
            if held is not None:
                self.channels[topic].log(held[1], log_time=held[0])

    def stop(self) -> None:
        with contextlib.suppress(Exception):
            self.ws.stop()


def _listener(server: Server) -> Any:
    """The SDK's callbacks: a late subscriber to a topic sent once is sent its message again."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client: Any, channel: Any) -> None:
            server.subscribed.set()
            if channel.topic in LATCHED:
                server.resend_latched(channel.topic)

    return Listener()


class LiveViews:
    """The views of a run whose messages come one by one (the server process's side)."""

    def __init__(self, server: Server, say: Callable[[str], None]) -> None:
        self.server, self.say = server, say
        self.run_id = ""
        self.truth: npt.NDArray[np.float64] | None = None
        self.views: Views | None = None
        self.place = Placement()
        self.index = 0
        self.sent = 0
        self.stopped = False

    def start(self, meta: dict[str, str], truth: npt.NDArray[np.float64]) -> None:
        self.run_id, self.truth = meta.get("run_id", ""), truth
        try:
            scenario = json.loads(meta.get("scenario", "{}"))
        except json.JSONDecodeError:
            scenario = {}
        self.place, note = placement_of(SimpleNamespace(scenario=scenario, truth=truth))  # type: ignore[arg-type]
        if note:
            self.say(note)

    def message(self, key: str, payload: bytes, log_time: int) -> None:
        prefix = f"commap/{self.run_id}/"
        suffix = key[len(prefix) :] if key.startswith(prefix) else ""
        m = Msg(self.index, key, suffix, encoding_of(key), log_time, payload, -1)
        self.index += 1
        if self.stopped or self.truth is None:
            return
        if self.views is None:
            if not suffix.startswith("hello/"):
                return  # nothing is shown before the run's parameters are known
            try:
                hello = control.decode(payload)
            except ProtocolError:
                return
            if not isinstance(hello, control.Hello):
                return
            run = LiveRun(self.run_id, hello.config)
            try:
                stream = ViewStream(run, hello.config, self.truth)
            except RecordingError as exn:
                self.stopped = True
                self.say(f"no live view: {exn}; the run goes on")
                return
            self.views = Views(stream, self.truth, self.place)
        self._send(lambda v: v.add(m))

    def finish(self) -> None:
        if self.views is not None and not self.stopped:
            self._send(lambda v: v.finish())

    def _send(self, make: Callable[[Views], list[View]]) -> None:
        assert self.views is not None
        try:
            self.sent += self.server.send(make(self.views))
        except RecordingError as exn:  # bytes the fresh Seeker cannot take: the view stops
            self.stopped = True
            self.say(f"the live view stops: {exn}; the run goes on")


# ---- replay ----------------------------------------------------------------------------------


def serve_recording(
    rec: Recording,
    server: Server,
    rate: float = 1.0,
    loop: bool = False,
    wait_s: float = 0.0,
    on_pass: Callable[[int], None] | None = None,
) -> int:
    """Send ``rec``'s views at the recorded pace × ``rate`` (again and again with ``loop``,
    until interrupted); returns the view messages sent. First waits, at most ``wait_s``, for a
    client to subscribe (and :data:`SETTLE_S` more for its other subscriptions)."""
    if not rate > 0:
        raise RecordingError(
            f"--rate {rate} must be > 0 (1 = the recorded pace, 2 = twice as fast)"
        )
    sent, passes = 0, 0
    if server.subscribed.wait(wait_s):
        time.sleep(SETTLE_S)
    place, _ = placement_of(rec)
    while True:
        views = Views(ViewStream(rec, rec.config, rec.truth), rec.truth, place)
        first = rec.messages[0].log_time if rec.messages else 0
        t0 = time.monotonic()
        for m in rec.messages:
            out = views.add(m)
            if out:
                ahead = (m.log_time - first) / 1e9 / rate - (time.monotonic() - t0)
                if ahead > 0:
                    time.sleep(ahead)
                sent += server.send(out)
        sent += server.send(views.finish())
        passes += 1
        if on_pass is not None:
            on_pass(passes)
        if not loop:
            return sent
        rec.faults.clear()  # the next pass reports nothing twice


# ---- the server process ----------------------------------------------------------------------


def lowest_priority() -> None:
    """Run this process (and the threads it starts after) only on CPU time nobody else wants:
    Linux's SCHED_IDLE where there is one, else ``nice`` :data:`NICE`; and its session's
    autogroup (it is started in a session of its own) at nice :data:`NICE`.

    Why the autogroup: Linux shares the CPU fairly between sessions first, then between the
    tasks of a session. In the world's session a viewer at SCHED_IDLE would run whenever the
    robots wait on each other, and the CPU time it took would count against the session, whose
    robots then wait longer for a CPU when they wake (on a busy machine this made the tick
    ~30 % slower). In a session of its own at nice 19 it takes only what the others leave."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        with contextlib.suppress(OSError):
            os.nice(NICE)
    with contextlib.suppress(OSError), open("/proc/self/autogroup", "w") as fh:
        fh.write(str(NICE))


def normal_priority() -> None:
    """Back to an ordinary process once the run is over (so the views left are shown soon),
    where the system lets it (raising a priority may need CAP_SYS_NICE); every thread."""
    with contextlib.suppress(OSError), open("/proc/self/autogroup", "w") as fh:
        fh.write("0")
    with contextlib.suppress(OSError, AttributeError):
        for tid in os.listdir("/proc/self/task"):
            with contextlib.suppress(OSError):
                os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))


def main(argv: list[str] | None = None) -> int:
    """The server process of ``commap world --foxglove``: msgpack frames on stdin (``start`` with
    the metadata and the true map, then ``msg`` per recorded message), "ready PORT" or "error
    LINE" on stdout; ends at the end of stdin."""
    p = argparse.ArgumentParser(prog="python -m tools.recording.live")
    p.add_argument("--host", required=True)
    p.add_argument("--port", type=int, required=True)
    args = p.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C goes to the world, which ends us
    # the world's sign that the run is over (the frames still in the pipe are then shown at
    # an ordinary priority: nothing is left to slow down)
    signal.signal(signal.SIGUSR1, lambda signum, frame: normal_priority())
    lowest_priority()

    def say(line: str) -> None:
        print(f"commap world: foxglove: {line}", file=sys.stderr, flush=True)

    try:
        server = Server(args.host, args.port)
    except LiveError as exn:
        print(f"error {exn}", flush=True)
        return 1
    print(f"ready {server.port}", flush=True)
    live = LiveViews(server, say)
    unpacker = msgpack.Unpacker(raw=False, max_buffer_size=MAX_FRAME_BYTES)
    try:
        while chunk := os.read(0, 1 << 16):
            unpacker.feed(chunk)
            for frame in unpacker:
                if frame[0] == "start":
                    live.start(frame[1], np.load(io.BytesIO(frame[2]), allow_pickle=False))
                elif frame[0] == "msg":
                    live.message(frame[1], frame[2], frame[3])
        live.finish()
        time.sleep(LINGER_S)
    finally:
        server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
