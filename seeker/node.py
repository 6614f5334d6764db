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

from protocol import control, keys
from protocol.config import RunConfig
from protocol.errors import DecodeError

from .agent import SeekerAgent

Output = list[tuple[str, bytes]]


class SeekerNode:
    """Seeker ``index``'s node. In a team its keys carry its name (``sense/seeker/1``,
    ``path/seeker/1``, ``move/seeker/1``) and it hears one abstraction per Supporter flying this
    tick (``abstraction/supporter/<j>/seeker/1``); it moves once it has them all, adding them
    in Supporter index order (``SeekerAgent.on_abstractions``)."""

    def __init__(self, cfg: RunConfig, index: int = 0) -> None:
        self.cfg = cfg
        self.index = index
        self.role = keys.robot("seeker", index, cfg.team)
        me = self.role if cfg.team else None
        self.sense_key = f"sense/{self.role}"
        self.path_key = keys.kind_path(me)
        self.move_key = keys.kind_move(me)
        # the link keys from every Supporter, by Supporter index
        self.links = {
            keys.kind_abstraction(keys.robot("supporter", j, True) if cfg.team else None, me): j
            for j in range(cfg.supporters)
        }
        self.inputs: tuple[str, ...] = (self.sense_key, *self.links)
        self.outputs: tuple[str, ...] = (self.path_key, self.move_key)
        self.agent = SeekerAgent(cfg, index)
        self.tick = -1
        self.out_tick = -1  # the tick of what the last call returned
        self.sent: dict[str, bytes] = {}  # what this tick sent so far (path, move)
        self.got: dict[int, bytes] = {}  # this tick's abstractions, by Supporter index
        self.applied = False  # this tick's abstractions are in the agent
        self.repeats = 0

    def _move(self) -> Output:
        self.sent["move"] = control.encode(control.Move(self.tick, self.agent.next_move()))
        return [(self.move_key, self.sent["move"])]

    def idle(self) -> bool:
        """The Seeker has no work to do ahead of its messages (see ``tools.runtime.robot.Inbox``)."""
        return False

    def on_message(self, topic: str, payload: bytes, tick: int | None = None) -> Output:
        self.out_tick = self.tick
        if topic == self.sense_key:
            m = control.decode(payload)
            if isinstance(m, control.Sense) and m.tick <= self.tick:
                return self._repeat(m.tick)
            if not isinstance(m, control.Sense) or m.tick != self.tick + 1:
                raise DecodeError(f"expected the Sense of tick {self.tick + 1} on {topic}, got {m}")
            self.tick = self.out_tick = m.tick
            self.sent, self.got, self.applied = {}, {}, False
            path = self.agent.on_sense(m.tick, m.pos, m.values)
            if self.cfg.helpers(m.tick):
                self.sent["path"] = path
                return [(self.path_key, path)]
            return self._move()
        if topic in self.links:
            j = self.links[topic]
            if tick is not None and tick < self.tick:
                self.repeats += 1
                return []  # an earlier tick's, sent again: long applied
            if j not in self.cfg.helpers(self.tick):
                raise DecodeError(
                    f"tick {self.tick}: an abstraction from supporter {j} after its route ended"
                )
            if j in self.got:
                if payload != self.got[j]:
                    raise DecodeError(
                        f"tick {self.tick}: a second, different abstraction from supporter {j} "
                        f"({len(payload)} bytes)"
                    )
                return self._repeat(self.tick, ("move",)) if self.applied else self._count()
            self.got[j] = payload
            if len(self.got) < len(self.cfg.helpers(self.tick)):
                return []
            self.agent.on_abstractions(sorted(self.got.items()))
            self.applied = True
            return self._move()
        raise DecodeError(f"the Seeker does not listen to {topic}")

    def _count(self) -> Output:
        self.repeats += 1
        return []

    def _repeat(self, tick: int, what: tuple[str, ...] = ("path", "move")) -> Output:
        """A message that came before: this tick's answers again, the same bytes; else nothing.

        A repeated Sense gets the Path and the Move; a repeated abstraction only the Move (the
        Path would make the Supporter send its abstraction once more, and so on)."""
        self.repeats += 1
        if tick != self.tick:
            return []
        key = {"path": self.path_key, "move": self.move_key}
        return [(key[k], self.sent[k]) for k in what if k in self.sent]
