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

Under the scout route (``protocol.scout``, a pair) each abstraction but the route's last is
followed by a ``fly`` to the world: the Supporter's cell of the next tick, which the world checks
and senses at. It goes right after the abstraction, so the world's sense-ahead still overlaps the
Supporter's speculation with the Seeker's work; what that costs per tick is one scout step.

In a team (docs/protocol.md, "Teams") it hears every Seeker's Path (``path/seeker/<i>``) and,
for its mirrors, every other flying Supporter's abstraction to every Seeker
(``abstraction/supporter/<k>/seeker/<i>``, tick-tagged). It answers each Seeker as soon as that
Seeker's Path is there (so the links are worked on one after another, while the other Seekers'
Paths are on their way), and a tick is over when every Seeker still going has its abstraction
and every link's mirror has the tick's rows of all Supporters (``SupporterAgent.on_peers``).

Outages (docs/protocol.md, "Outages"): the runtime passes the tick the Seeker tagged its Path
with, and tags each abstraction with :attr:`SupporterNode.out_tick`. A Sense or a Path that came
before is never applied twice: one of the tick last answered gets that abstraction again (the very
bytes), one already waiting in the queue is dropped.
"""

from __future__ import annotations

from collections.abc import Iterator

from protocol import control, keys
from protocol.config import RunConfig
from protocol.errors import DecodeError

from .agent import SupporterAgent

Output = list[tuple[str, bytes]]
MAX_PENDING = 4  # lockstep: at most one tick ahead; more is a broken peer


class SupporterNode:
    def __init__(self, cfg: RunConfig, speculate: bool = True, index: int = 0) -> None:
        self.cfg, self.speculate, self.index = cfg, speculate, index
        self.role = keys.robot("supporter", index, cfg.team)
        me = self.role if cfg.team else None

        def seeker(i: int) -> str | None:
            return keys.robot("seeker", i, True) if cfg.team else None

        m = len(cfg.seekers)
        self.sense_key = f"sense/{self.role}"
        self.path_keys = {keys.kind_path(seeker(i)): i for i in range(m)}
        self.out_keys = {i: keys.kind_abstraction(me, seeker(i)) for i in range(m)}
        self.peer_keys = {
            keys.kind_abstraction(keys.robot("supporter", k, True), seeker(i)): (k, i)
            for k in range(cfg.supporters)
            if k != index
            for i in range(m)
        }
        self.inputs: tuple[str, ...] = (self.sense_key, *self.path_keys, *self.peer_keys)
        # the scout route (a pair): each abstraction but the route's last is followed by a fly
        # to the world, its cell of the next tick (docs/protocol.md §1.1)
        scout = ("fly",) if cfg.route == "scout" else ()
        self.outputs: tuple[str, ...] = (*self.out_keys.values(), *scout)
        self.flies: dict[int, bytes] = {}  # tick -> the fly sent after its abstraction
        self.agent = SupporterAgent(cfg, index)
        self.senses: list[control.Sense] = []
        self.paths: dict[int, list[bytes]] = {i: [] for i in range(m)}
        self.peers: dict[tuple[int, int], dict[int, bytes]] = {}  # (tick, seeker) -> k -> bytes
        self.tick = 0
        self.applied = False  # the first queued Sense is already in the agent
        self.going = list(range(m))  # the Seekers this tick serves
        self.answered: dict[int, bytes] = {}  # this tick's abstractions, by Seeker
        self.settled: set[int] = set()  # the Seekers whose mirror has this tick's rows
        self.work: Iterator[None] | None = None  # speculation while Paths are on their way
        self.out_tick = -1  # the tick of the abstraction the last call returned
        self.last: dict[int, bytes] = {}  # the abstractions of tick self.tick - 1
        self.repeats = 0

    def _again(self, tick: int, seekers: list[int] | None = None) -> Output:
        """A message of tick ``tick`` that came before: what this robot answered then, again."""
        self.repeats += 1
        sent = self.answered if tick == self.tick else self.last if tick == self.tick - 1 else {}
        out = [
            (self.out_keys[i], p)
            for i, p in sorted(sent.items())
            if seekers is None or i in seekers
        ]
        if out and tick in self.flies:
            out.append(("fly", self.flies[tick]))  # the very bytes again
        if out:
            self.out_tick = tick
        return out

    def _path_tick(self, i: int) -> int:
        """The tick of the next Path from Seeker ``i`` (the k-th Path it sends is tick k)."""
        return self.tick + (i in self.answered) + len(self.paths[i])

    def on_message(self, topic: str, payload: bytes, tick: int | None = None) -> Output:
        if topic == self.sense_key:
            m = control.decode(payload)
            if isinstance(m, control.Sense) and m.tick < self.tick + len(self.senses):
                return self._again(m.tick)  # answered, or already waiting for its Paths
            if not isinstance(m, control.Sense) or m.tick != self.tick + len(self.senses):
                raise DecodeError(
                    f"expected the Sense of tick {self.tick + len(self.senses)} on {topic}, got {m}"
                )
            if m.tick >= len(self.agent.route):
                raise DecodeError(
                    f"tick {m.tick}: a Sense arrived after the route ended "
                    f"(T_B,max = {len(self.agent.route)})"
                )
            self.senses.append(m)
        elif topic in self.path_keys:
            i = self.path_keys[topic]
            if tick is not None and tick < self._path_tick(i):
                return self._again(tick, [i])
            if (tick if tick is not None else self._path_tick(i)) >= len(self.agent.route):
                return []  # its route has ended: the other Supporters still serve this Seeker
            self.paths[i].append(payload)
        elif topic in self.peer_keys:
            k, i = self.peer_keys[topic]
            if tick is None:
                raise DecodeError(f"{topic}: an abstraction without its tick tag")
            if tick >= len(self.agent.route):
                return []  # its route has ended: it mirrors nothing any more
            if tick < self.tick or (tick == self.tick and i in self.settled):
                self.repeats += 1
                return []  # applied already
            got = self.peers.setdefault((tick, i), {})
            if k in got:
                if got[k] != payload:
                    raise DecodeError(f"tick {tick}: two different abstractions on {topic}")
                self.repeats += 1
                return []
            got[k] = payload
        else:
            raise DecodeError(f"the Supporter does not listen to {topic}")
        if (
            len(self.senses) > MAX_PENDING
            or any(len(q) > MAX_PENDING for q in self.paths.values())
            or len(self.peers) > MAX_PENDING * len(self.paths)
        ):
            raise DecodeError(
                f"tick {self.tick}: more than {MAX_PENDING} messages ahead of the lockstep"
            )
        return self._advance()

    def _advance(self) -> Output:
        """Answer every Path it can, settle every link it can, finish ticks while it can."""
        out: Output = []
        while self.senses:
            s = self.senses[0]
            if not self.applied:
                self.agent.on_sense(s.tick, s.pos, s.values)
                self.applied, self.work = True, None
            for i in self.going:
                if i not in self.answered and self.paths[i]:
                    self.work = None
                    sent = self.agent.on_path(self.paths[i].pop(0), i)
                    self.answered[i] = sent.payload
                    out.append((self.out_keys[i], self.answered[i]))
                    self.out_tick = s.tick
                    if sent.fly is not None:  # right after the abstraction: the world senses ahead
                        fly = control.encode(control.Fly(s.tick + 1, sent.fly))
                        self.flies = {t: f for t, f in self.flies.items() if t >= s.tick - 1}
                        self.flies[s.tick] = fly
                        out.append(("fly", fly))
                if i in self.answered and i not in self.settled:
                    want = self.agent.peers()
                    got = self.peers.get((s.tick, i), {})
                    if want and not set(want) <= set(got):
                        continue
                    if want:
                        self.agent.on_peers(i, {k: got[k] for k in want})
                        self.peers.pop((s.tick, i), None)
                    self.settled.add(i)
            if len(self.settled) < len(self.going):
                break
            self.last, self.answered, self.settled = self.answered, {}, set()
            self.going = [i for i in self.going if not self.agent.links[i].done]
            self.senses.pop(0)
            self.tick, self.applied, self.work = s.tick + 1, False, None
        waiting = [i for i in self.going if i not in self.answered]
        if self.applied and self.work is None and self.speculate and waiting:
            self.work = self.agent.speculate(waiting)
        return out

    def idle(self) -> bool:
        """One unit of speculative work while nothing is in the inbox; False when none is left."""
        if self.work is None:
            return False
        if next(self.work, StopIteration) is StopIteration:
            self.work = None
            return False
        return True
