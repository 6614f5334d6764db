"""How a robot meets its world and knows it is still there: the hello it answers, the worlds it
refuses, and the probe that tells a quiet world from a gone one (docs/running.md, "Timeouts").

A robot without ``--run-id`` serves the first world whose hello (``commap/<run>/hello/<role>``)
reaches it; it keeps answering that world's hellos (the world repeats them while the other robots
join: they are its sign of life) and refuses every other world's, saying at once, once per run,
which runs it saw and that ``--run-id`` separates them. A world that fails before its robots
joined says so on the same key, an :class:`protocol.control.Abort` in place of the Hello: the
robot it reaches (the first word it has from any world, or from its own) exits with the world's
reason instead of waiting for a hello that will not come.

Silence is counted the same way by every role: from the last sign of life of the peer it waits
on, and a peer silent longer than ``--peer-timeout`` is lost. A robot's signs of life of the
world are its messages (the world sends a waiting tick's Senses again every two seconds) and,
while nothing comes, the answer to a liveliness query of the world's token (:class:`WorldProbe`):
the world's router answers it, so a world that is frozen, cut off or gone does not, and a world
that is only waiting for the other robot does.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable

import zenoh

from protocol import control, keys
from protocol.errors import DecodeError

log = logging.getLogger(__name__)
PROBE_S = 2.0  # after this long without a message, ask for the world's token (again)
PROBE_TIMEOUT_S = 1.0

Events = queue.Queue[tuple[str, object]]


def run_of(key: str) -> str:
    """The run id of a key ``commap/<run>/...``."""
    parts = key.split("/")
    return parts[1] if len(parts) > 1 else ""


class Greeter:
    """The robot's hello queryable (declared for the robot's whole life) and its abort topic.

    Puts ``("hello", Hello)`` on ``events`` for the world it accepts, ``("abort", bytes)`` for an
    Abort of that world (or of a world that failed before any greeted this robot)."""

    def __init__(
        self,
        role: str,
        run_id: str | None,
        events: Events,
        say: Callable[[str], None],
        names: tuple[str, ...] | None = None,
    ) -> None:
        self.role, self.run_id, self.events, self.say = role, run_id, events, say
        self.names = names or (role,)  # the robot names it answers as (robot 0: role, role/0)
        self.run: str | None = None  # the run this robot serves, once a world's word is taken
        self.heard = time.monotonic()  # the last hello (or abort) of that run
        self._lock = threading.Lock()
        self._warned: set[str] = set()

    @property
    def selector(self) -> str:
        return keys.hello(self.run_id or "*", self.role)

    @property
    def selectors(self) -> list[str]:
        """One hello key per name it answers as."""
        return [keys.hello(self.run_id or "*", n) for n in self.names]

    def _take(self, run: str) -> str | None:
        """``"new"`` if ``run`` is now this robot's run (the first world's word decides),
        ``"same"`` if it was already, None if the robot serves another."""
        with self._lock:
            how = "same"
            if self.run is None:
                self.run, how = run, "new"
            if self.run != run:
                return None
            self.heard = time.monotonic()
            return how

    def on_query(self, query: zenoh.Query) -> None:
        run = run_of(str(query.key_expr))
        try:
            msg = control.decode(query.payload.to_bytes() if query.payload is not None else b"")
            if isinstance(msg, control.Hello) and (msg.role not in self.names or msg.run_id != run):
                raise DecodeError(
                    f"expected a Hello for the {' or '.join(self.names)} of run {run}, got {msg}"
                )
            if not isinstance(msg, control.Hello | control.Abort):
                raise DecodeError(f"expected a Hello or an Abort, got {msg}")
        except DecodeError as exn:
            query.reply_err(str(exn).encode())
            log.warning("refused a hello: %s", exn)
            return
        how = self._take(run)
        if how is None:
            query.reply_err(f"the {self.role} already serves run {self.run}".encode())
            if isinstance(msg, control.Hello):  # another run's failure is not this one's news
                self._refused(run)
            return
        query.reply(str(query.key_expr), b"ok")
        if isinstance(msg, control.Abort):
            self.events.put(("abort", control.encode(msg)))
        elif how == "new":
            self.events.put(("hello", msg))
        # a repeat of the accepted world's hello is only its sign of life (self.heard)

    def on_abort(self, sample: zenoh.Sample) -> None:
        """``commap/<run-id or *>/abort``, subscribed from the start: an abort of this robot's
        run, even one that comes while it is still setting up."""
        run = run_of(str(sample.key_expr))
        if self.run == run:
            self.events.put(("abort", sample.payload.to_bytes()))

    def _refused(self, run: str) -> None:
        if run in self._warned:
            return
        self._warned.add(run)
        self.say(
            f"commap {self.role}: refused the hello of run {run}: this {self.role} serves run "
            f"{self.run}, the first world to greet it; with several runs on one router, start "
            f"each robot with --run-id (here --run-id {self.run} or --run-id {run})"
        )


class WorldProbe:
    """Liveliness queries of the world's token, answered by the world's router (module
    docstring); :attr:`answered` is when the last answer came. The robot must not subscribe to
    that token itself: its session would then answer the query from its own copy."""

    def __init__(self, session: zenoh.Session, run: str) -> None:
        self.session, self.key = session, keys.alive(run, "world")
        self.answered = 0.0
        self._sent = 0.0

    def _on_reply(self, reply: zenoh.Reply) -> None:
        if reply.ok is not None:
            self.answered = time.monotonic()

    def maybe_send(self, quiet_since: float) -> None:
        """Ask again when nothing has come for :data:`PROBE_S` and no query is pending."""
        now = time.monotonic()
        if now - quiet_since < PROBE_S or now - self._sent < PROBE_S:
            return
        self._sent = now
        try:
            self.session.liveliness().get(self.key, handler=self._on_reply, timeout=PROBE_TIMEOUT_S)
        except zenoh.ZError:  # the session is closing: no answer, which is what it means
            log.debug("liveliness query failed", exc_info=True)
