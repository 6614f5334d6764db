"""The Supporter's node logic, sans-IO: which keys it listens to and what it answers.

Per tick it needs its own Sense (from the world) and the Seeker's Path (from the Seeker, via the
router); they may arrive in either order, so both are queued and the abstraction is computed when
both of the same tick are there. Paths carry no tick: the k-th path is tick k (the Seeker sends
one per tick while the route lasts).

A Sense that arrives before its Path (the usual order: the Seeker plans first, and the world sends
the Supporter's Sense as early as it can) is applied at once, and the agent's speculation
(:meth:`SupporterAgent.speculate`) becomes the node's idle work: the runtime calls :meth:`idle`,
one bounded unit at a time, whenever its inbox is empty. Speculating only fills caches, so the
bytes sent are the same however much of it is done (in-process runs do none).

Outages (docs/protocol.md, "Outages"): the runtime passes the tick the Seeker tagged its Path
with, and tags each abstraction with :attr:`SupporterNode.out_tick`. A Sense or a Path that came
before is never applied twice: one of the tick last answered gets that abstraction again (the very
bytes), one already waiting in the queue is dropped.
"""

from __future__ import annotations

from collections.abc import Iterator

from protocol import control
from protocol.config import RunConfig
from protocol.errors import DecodeError

from .agent import SupporterAgent

Output = list[tuple[str, bytes]]
MAX_PENDING = 4  # lockstep: at most one tick ahead; more is a broken peer


class SupporterNode:
    role: str = "supporter"
    inputs: tuple[str, ...] = ("sense/supporter", "path")

    def __init__(self, cfg: RunConfig, speculate: bool = True) -> None:
        self.cfg, self.speculate = cfg, speculate
        self.agent = SupporterAgent(cfg)
        self.senses: list[control.Sense] = []
        self.paths: list[bytes] = []
        self.tick = 0
        self.applied = False  # the first queued Sense is already in the agent
        self.work: Iterator[None] | None = None  # speculation while its Path is on its way
        self.out_tick = -1  # the tick of the abstraction the last call returned
        self.last: bytes | None = None  # the abstraction of tick self.tick - 1
        self.repeats = 0

    def _again(self, tick: int) -> Output:
        """A message of tick ``tick`` that came before: the abstraction again if it answered it."""
        self.repeats += 1
        if tick == self.tick - 1 and self.last is not None:
            self.out_tick = tick
            return [("abstraction", self.last)]
        return []

    def on_message(self, topic: str, payload: bytes, tick: int | None = None) -> Output:
        if topic == "sense/supporter":
            m = control.decode(payload)
            if isinstance(m, control.Sense) and m.tick < self.tick:
                return self._again(m.tick)
            if isinstance(m, control.Sense) and m.tick < self.tick + len(self.senses):
                return self._again(m.tick)  # already waiting for its Path
            if not isinstance(m, control.Sense) or m.tick != self.tick + len(self.senses):
                raise DecodeError(
                    f"expected the Sense of tick {self.tick + len(self.senses)} on {topic}, got {m}"
                )
            self.senses.append(m)
        elif topic == "path":
            if tick is not None and tick < self.tick + len(self.paths):
                return self._again(tick)
            self.paths.append(payload)
        else:
            raise DecodeError(f"the Supporter does not listen to {topic}")
        if len(self.senses) > MAX_PENDING or len(self.paths) > MAX_PENDING:
            raise DecodeError(
                f"tick {self.tick}: more than {MAX_PENDING} messages ahead of the lockstep"
            )
        out: Output = []
        while self.senses and self.paths:
            s, p = self.senses.pop(0), self.paths.pop(0)
            if s.tick >= self.cfg.t_max:
                raise DecodeError(
                    f"tick {s.tick}: a Sense arrived after the route ended (T_B,max = {self.cfg.t_max})"
                )
            if not self.applied:
                self.agent.on_sense(s.tick, s.pos, s.values)
            self.applied, self.work = False, None
            self.last = self.agent.on_path(p).payload
            out.append(("abstraction", self.last))
            self.tick, self.out_tick = s.tick + 1, s.tick
        if self.senses and not self.paths and not self.applied:
            s = self.senses[0]
            if s.tick < self.cfg.t_max:  # past the route the Path's arrival raises, above
                self.agent.on_sense(s.tick, s.pos, s.values)
                self.applied = True
                self.work = self.agent.speculate() if self.speculate else None
        return out

    def idle(self) -> bool:
        """One unit of speculative work while nothing is in the inbox; False when none is left."""
        if self.work is None:
            return False
        if next(self.work, StopIteration) is StopIteration:
            self.work = None
            return False
        return True
