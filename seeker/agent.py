"""The sans-IO Seeker: sensed windows and abstraction payloads in, path payloads and moves out."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from protocol.config import RunConfig
from protocol.decoder import Decoder
from protocol.knowledge import Knowledge
from protocol.link import SeekerModel
from protocol.messages import Path, encode_path

from . import incremental
from .incremental import IncrementalPlanner
from .planner import Plan, move_of, moves_of, planning_cost

Cell = tuple[int, int]


class SeekerAgent:
    """Seeker ``index`` of the run (0 in a pair): it plans alone toward its own goal and knows
    nothing of the other Seekers (docs/protocol.md, "Teams")."""

    def __init__(self, cfg: RunConfig, index: int = 0) -> None:
        incremental.load()  # the compiled planner, before the run rather than in its first tick
        self.cfg = cfg
        self.index = index
        me = cfg.seekers[index]
        self.goal: Cell = me.goal
        self.model = SeekerModel(cfg, index)
        self.decoder = Decoder()
        self.position: Cell = me.start
        self.tick = -1
        self.estimate = np.full(cfg.shape[0] * cfg.shape[1], 0.5)
        self.plan: Plan | None = None
        self._planner: IncrementalPlanner | None = None
        self._fixed = np.zeros(self.estimate.size, dtype=bool)  # what the planner's costs saw

    @property
    def knowledge(self) -> Knowledge:
        return self.model.knowledge

    def _replan(self) -> Plan:
        """Decode, hand the planner the cells whose cost changed, plan from here.

        Only a cell fixed or in a row (``Knowledge.touched``) can have changed its estimate or
        become fixed since the last replan (every other cell keeps the prior), so only those are
        compared: the work follows what the Seeker knows, not the map's size.
        """
        k = self.model.knowledge
        old, self.estimate = self.estimate, self.decoder.decode(k).x
        if self._planner is None:
            cost = planning_cost(
                self.estimate, k.fixed, self.cfg.a, self.cfg.epsilon, self.cfg.walls
            )
            self._planner = IncrementalPlanner(cost.reshape(self.cfg.shape), self.goal)
            self._fixed = k.fixed.copy()
        else:
            t = k.touched
            fixed = k.fixed[t]
            changed = t[(old[t] != self.estimate[t]) | (self._fixed[t] != fixed)]
            x = self.estimate[changed]
            cost = planning_cost(
                x, k.fixed[changed], self.cfg.a, self.cfg.epsilon, self.cfg.walls, n=k.size
            )
            self._planner.update(changed, cost)
            self._fixed[t] = fixed
        self.plan = self._planner.plan(self.position)
        return self.plan

    def on_sense(self, tick: int, position: Cell, values: npt.ArrayLike) -> bytes:
        """Its window at ``tick`` (true values, row-major): measure, decode, plan.

        Returns the Path payload for the Supporter.
        """
        self.tick, self.position = tick, position
        self.model.seeker_at(position, values)
        p = self._replan()
        moves = moves_of(p.path)
        return encode_path(Path(position, moves), self.cfg.shape)[0]

    def on_abstraction(self, payload: bytes) -> None:
        """The Supporter's (θ, o) for this tick: add its rows, decode, replan."""
        self.on_abstractions([(0, payload)])

    def on_abstractions(self, got: list[tuple[int, bytes]]) -> None:
        """This tick's (θ, o) of every Supporter, ``(index, payload)`` in index order: add
        their rows (``SeekerModel.abstractions``), decode once, replan."""
        self.model.abstractions(self.tick, got)
        self._replan()

    def next_move(self) -> int:
        """The first move of the current plan (0 UP, 1 DOWN, 2 LEFT, 3 RIGHT)."""
        if self.plan is None or len(self.plan.path) < 2:
            raise RuntimeError("no move: the Seeker has no plan or is at its goal")
        return move_of(self.plan.path[0], self.plan.path[1])
