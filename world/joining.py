"""The world's side of the start-up: whom it greeted, who is setting up, who went away, and
what it says when a robot does not join (docs/running.md, "Timeouts").

A robot answers the hello, declares its ``joined`` token at once, loads its kernels and makes
its node (seconds; tens of seconds on a first run), then declares its subscribers and its
``alive`` token: the world starts when every robot is alive. Meanwhile the world repeats the
hello to every robot that answered (every :data:`REPEAT_S`), alive ones too, until the run
starts: the repeat is the world's sign of life to a robot still setting up (so a robot counts
the world's silence as the world counts its robots'), and it finds a second robot answering as
one that has joined, however late before the start the twin came. What can go wrong is named:

- nobody answered (the robot is not running, or connected elsewhere): "did not join";
- the robot answered, then its ``joined`` token went away (it was killed, or it froze or was
  cut off past its link's lease): waited for up to ``--peer-timeout``, as in the middle of a
  run, then named with the time it went away;
- it answered and is still setting up one join timeout after its answer (frozen, or compiling on
  a loaded machine; each robot gets the join timeout to answer and again to set up): named so;
- a robot refused the hello (it already serves another run: robots started without
  ``--run-id`` on a router with several runs): said at once, once, naming both runs;
- two robots of one role answered (the same cause): the run cannot tell them apart, and fails at
  once naming ``--run-id``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import zenoh

from protocol import keys

from .errors import DuplicateRobot, JoinFailed, JoinTimeout

log = logging.getLogger(__name__)
REPEAT_S = 2.0  # a robot that answered gets the hello again this often until it is alive
QUERY_S = 0.5  # one hello query waits this long for its answers


@dataclass
class Seat:
    """One role's progress through the start-up (times are ``time.monotonic()``)."""

    role: str
    answered: float | None = None  # when it first answered the hello
    greeted: float = 0.0  # when the hello last went to it
    joined: bool = False  # its joined token is present
    away: float | None = None  # when its joined token went away (None while present)
    alive: bool = False


class Joining:
    """The start-up of one run: :meth:`greet` each round, the token events, :meth:`check`."""

    def __init__(
        self,
        run: str,
        roles: tuple[str, ...],
        peer_timeout_s: float,
        say: Callable[[str], None] = log.warning,
    ) -> None:
        self.run, self.peer_timeout_s, self.say = run, peer_timeout_s, say
        self.seats = {r: Seat(r) for r in roles}
        self.t0 = time.monotonic()
        self._said: set[str] = set()
        self.refusals: dict[str, str] = {}  # role -> what a robot of that role answered

    def answered(self) -> set[str]:
        return {s.role for s in self.seats.values() if s.answered is not None}

    def done(self) -> bool:
        return all(s.alive for s in self.seats.values())

    def greet(self, session: zenoh.Session, hello: Callable[[str], bytes]) -> list[str]:
        """Send the hello to every robot that has not answered, and again every
        :data:`REPEAT_S` to one that has (alive or not: a twin may come at any time before the
        start); returns the roles that answered for the first time."""
        first: list[str] = []
        for seat in self.seats.values():
            now = time.monotonic()
            if seat.answered is not None and now - seat.greeted < REPEAT_S:
                continue
            seat.greeted = now
            oks = 0
            for reply in session.get(
                keys.hello(self.run, seat.role),
                payload=hello(seat.role),
                timeout=QUERY_S,
                # every robot answering as the role, each reply kept (not merged into one)
                target=zenoh.QueryTarget.ALL,
                consolidation=zenoh.ConsolidationMode.NONE,
            ):
                if reply.ok is not None and reply.ok.payload.to_bytes() == b"ok":
                    oks += 1
                elif reply.err is not None:
                    self._refused(seat.role, reply.err.payload.to_bytes())
            if oks > 1 and "/" in seat.role:  # a team's robot (docs/protocol.md §14)
                raise DuplicateRobot(
                    f"{oks} robots answered as {seat.role} of run {self.run}: start each robot of "
                    "the team once, with its own --index (and --run-id on a shared router)"
                )
            if oks > 1:
                raise JoinFailed(
                    f"{oks} {seat.role}s answered the hello of run {self.run}: robots started "
                    "without --run-id on a router with several runs; start each robot with "
                    f"--run-id (here --run-id {self.run})"
                )
            if oks and seat.answered is None:
                seat.answered = time.monotonic()
                first.append(seat.role)
        return first

    def roll_call(self, session: zenoh.Session, hello: Callable[[str], bytes]) -> None:
        """Every robot alive: one more hello to each, just before the start, so a twin that
        came since the last round is found (:class:`DuplicateRobot`) before any tick."""
        for seat in self.seats.values():
            seat.greeted = 0.0
        self.greet(session, hello)

    def _refused(self, role: str, why: bytes) -> None:
        text = why.decode(errors="replace")[:200]
        self.refusals[role] = text
        if text in self._said:
            return
        self._said.add(text)
        self.say(
            f"run {self.run}: a {role} refused the hello: {text}; with several runs on one "
            f"router, start each robot with --run-id (here --run-id {self.run})"
        )

    def on_joined(self, role: str, present: bool) -> None:
        seat = self.seats.get(role)
        if seat is None:
            return
        if present:
            seat.joined, seat.away = True, None
        elif seat.joined or seat.answered is not None:
            seat.joined, seat.away = False, seat.away or time.monotonic()
            log.info(
                "run %s: the %s went away while setting up (%.1f s after the start)",
                self.run,
                role,
                seat.away - self.t0,
            )

    def on_alive(self, role: str) -> None:
        if role in self.seats:
            self.seats[role].alive = True

    def check(self, join_timeout_s: float) -> None:
        """JoinFailed for a robot away longer than the peer timeout; JoinTimeout for a robot
        that has not answered within the join timeout of the world's start, or not set up
        within the join timeout of its answer (a first run on a loaded machine compiles for
        long), naming what each did."""
        now = time.monotonic()
        for seat in self.seats.values():
            if seat.away is not None and not seat.alive and now - seat.away > self.peer_timeout_s:
                raise JoinFailed(self._what(seat, now))
        never = [s.role for s in self.seats.values() if s.answered is None]
        slow = [
            s
            for s in self.seats.values()
            if s.answered is not None and not s.alive and now - s.answered > join_timeout_s
        ]
        if slow or (never and now - self.t0 > join_timeout_s):
            if now - self.t0 <= join_timeout_s:
                never = []  # still in time to answer: only the slow ones are named
            lines = [self._what(s, now) for s in slow]
            if never:
                lines.insert(
                    0,
                    f"{', '.join(never)} did not join run {self.run!r} within "
                    f"{join_timeout_s:.0f} s; start "
                    + " and ".join(
                        f"`commap {m.replace('/', ' --index ')} --connect <this world's endpoint>`"
                        for m in never
                    ),
                )
            lines += [
                f"a {r} on this router refused the hello ({self.refusals[r]}): start each robot "
                f"with --run-id (here --run-id {self.run})"
                for r in never
                if r in self.refusals
            ]
            raise JoinTimeout("; ".join(lines))

    def _what(self, seat: Seat, now: float) -> str:
        at = (seat.answered or now) - self.t0
        if seat.away is not None:
            waited = (
                f"was not back within --peer-timeout {self.peer_timeout_s:.0f} s"
                if now - seat.away > self.peer_timeout_s
                else "was not back when its --join-timeout to set up ran out"
            )
            return (
                f"the {seat.role} answered the hello of run {self.run!r} {at:.1f} s after the "
                f"start, then went away {seat.away - self.t0:.1f} s after it (its process ended, "
                f"or it froze or was cut off past its link's lease) and {waited}"
            )
        return (
            f"the {seat.role} answered the hello of run {self.run!r} {at:.1f} s after the start "
            f"but was still setting up {now - (seat.answered or now):.0f} s later (frozen, or "
            "compiling its kernels on a loaded machine: a first run compiles them once)"
        )
