"""The Seeker's node logic, sans-IO: which keys it listens to and what it answers.

The Zenoh runtime (``tools.runtime.robot``) owns the session and calls :meth:`SeekerNode.on_message`
with the key suffix and the exact bytes; it publishes what the method returns. Per tick: a Sense
arrives → measure, plan, send the Path (while the Supporter is flying) or the Move; an
Abstraction arrives → add it, replan, send the Move.
"""

from __future__ import annotations

from protocol import sim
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

    def _helped(self, tick: int) -> bool:
        return self.cfg.mode != "u" and tick < self.cfg.t_max

    def _move(self) -> Output:
        return [("move", sim.encode(sim.Move(self.tick, self.agent.next_move())))]

    def idle(self) -> bool:
        """The Seeker has no work to do ahead of its messages (see ``tools.runtime.robot.Inbox``)."""
        return False

    def on_message(self, topic: str, payload: bytes) -> Output:
        if topic == "sense/seeker":
            m = sim.decode(payload)
            if not isinstance(m, sim.Sense) or m.tick != self.tick + 1:
                raise DecodeError(f"expected the Sense of tick {self.tick + 1} on {topic}, got {m}")
            self.tick = m.tick
            path = self.agent.on_sense(m.tick, m.pos, m.values)
            return [("path", path)] if self._helped(m.tick) else self._move()
        if topic == "abstraction":
            if not self._helped(self.tick):
                raise DecodeError(
                    f"tick {self.tick}: an abstraction arrived after the Supporter's route ended"
                )
            self.agent.on_abstraction(payload)
            return self._move()
        raise DecodeError(f"the Seeker does not listen to {topic}")
