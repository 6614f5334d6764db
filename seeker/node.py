"""The Seeker's node logic, sans-IO: which keys it listens to and what it answers.

The Zenoh runtime (``tools.runtime.robot``) owns the session and calls
:meth:`SeekerNode.on_message` with the key suffix, the exact bytes and the tick the sender tagged
them with (paths and abstractions carry no tick of their own); it publishes what the method
returns, tagged with :attr:`SeekerNode.out_tick`. Per tick: a Sense arrives → measure, plan, send
the Path (while the Supporter is flying) or the Move; an Abstraction arrives → add it, replan,
send the Move.

Outages (docs/protocol.md, "Outages"): the world sends a tick's Sense again when an answer is
late, and the Supporter its abstraction again when the Path comes again. A message of the
current tick that came before is answered with the very bytes sent the first time and applied
nothing; one of an earlier tick is dropped.
"""

from __future__ import annotations

from protocol import control
from protocol.config import RunConfig
from protocol.errors import DecodeError

from .agent import SeekerAgent

Output = list[tuple[str, bytes]]


class SeekerNode:
    role: str = "seeker"
    inputs: tuple[str, ...] = ("sense/seeker", "abstraction")

    def __init__(self, cfg: RunConfig) -> None:
        self.cfg = cfg
        self.agent = SeekerAgent(cfg)
        self.tick = -1
        self.out_tick = -1  # the tick of what the last call returned
        self.sent: dict[str, bytes] = {}  # what this tick sent so far (path, move)
        self.abstraction: bytes | None = None  # this tick's abstraction, once applied
        self.repeats = 0

    def _helped(self, tick: int) -> bool:
        return self.cfg.mode != "u" and tick < self.cfg.t_max

    def _move(self) -> Output:
        self.sent["move"] = control.encode(control.Move(self.tick, self.agent.next_move()))
        return [("move", self.sent["move"])]

    def idle(self) -> bool:
        """The Seeker has no work to do ahead of its messages (see ``tools.runtime.robot.Inbox``)."""
        return False

    def on_message(self, topic: str, payload: bytes, tick: int | None = None) -> Output:
        self.out_tick = self.tick
        if topic == "sense/seeker":
            m = control.decode(payload)
            if isinstance(m, control.Sense) and m.tick <= self.tick:
                return self._repeat(m.tick)
            if not isinstance(m, control.Sense) or m.tick != self.tick + 1:
                raise DecodeError(f"expected the Sense of tick {self.tick + 1} on {topic}, got {m}")
            self.tick = self.out_tick = m.tick
            self.sent, self.abstraction = {}, None
            path = self.agent.on_sense(m.tick, m.pos, m.values)
            if self._helped(m.tick):
                self.sent["path"] = path
                return [("path", path)]
            return self._move()
        if topic == "abstraction":
            if tick is not None and tick < self.tick:
                self.repeats += 1
                return []  # an earlier tick's, sent again: long applied
            if not self._helped(self.tick):
                raise DecodeError(
                    f"tick {self.tick}: an abstraction arrived after the Supporter's route ended"
                )
            if self.abstraction is not None:
                if payload != self.abstraction:
                    raise DecodeError(
                        f"tick {self.tick}: a second, different abstraction ({len(payload)} bytes)"
                    )
                return self._repeat(self.tick, ("move",))
            self.abstraction = payload
            self.agent.on_abstraction(payload)
            return self._move()
        raise DecodeError(f"the Seeker does not listen to {topic}")

    def _repeat(self, tick: int, what: tuple[str, ...] = ("path", "move")) -> Output:
        """A message that came before: this tick's answers again, the same bytes; else nothing.

        A repeated Sense gets the Path and the Move; a repeated abstraction only the Move (the
        Path would make the Supporter send its abstraction once more, and so on)."""
        self.repeats += 1
        if tick != self.tick:
            return []
        return [(k, self.sent[k]) for k in what if k in self.sent]
