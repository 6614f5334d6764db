"""The sans-IO Seeker: sensed windows and abstraction payloads in, path payloads and moves out."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from protocol.config import RunConfig
from protocol.decoder import Decoder
from protocol.knowledge import Knowledge
from protocol.messages import Path, decode_abstraction, encode_path

from .planner import Plan, move_of, plan, planning_cost

Cell = tuple[int, int]


class SeekerAgent:
    def __init__(self, cfg: RunConfig) -> None:
        self.cfg = cfg
        self.codebook = cfg.active_codebook
        self.knowledge = Knowledge(cfg.shape, cfg.n_m)
        self.decoder = Decoder()
        self.position: Cell = cfg.seeker_start
        self.tick = -1
        self.estimate = np.full(self.knowledge.size, 0.5)
        self.plan: Plan | None = None

    def _replan(self) -> Plan:
        self.estimate = self.decoder.decode(self.knowledge).x
        cost = planning_cost(
            self.estimate.reshape(self.cfg.shape),
            self.knowledge.fixed.reshape(self.cfg.shape),
            self.cfg.a,
            self.cfg.epsilon,
        )
        self.plan = plan(cost, self.position, self.cfg.goal)
        return self.plan

    def on_sense(
        self,
        tick: int,
        position: Cell,
        cells: npt.NDArray[np.int64],
        values: npt.NDArray[np.float64],
    ) -> bytes:
        """Its window at ``tick``: measure, decode, plan; returns the Path payload for the Supporter."""
        self.tick, self.position = tick, position
        self.knowledge.measure(cells, values)
        p = self._replan()
        moves = tuple(move_of(a, b) for a, b in zip(p.path, p.path[1:], strict=False))
        return encode_path(Path(position, moves), self.cfg.shape)[0]

    def on_abstraction(self, payload: bytes) -> None:
        """The Supporter's (θ, o) for this tick: add its rows, decode, replan."""
        center = self.cfg.supporter_route[self.tick]
        cb = self.codebook

        def k_of(theta: int) -> int:
            return len(cb.sent_blocks(theta, center, self.cfg.shape, self.knowledge.known))

        msg = decode_abstraction(payload, cb.index_bits, self.cfg.n_m, len(cb), k_of)
        blocks = cb.sent_blocks(msg.theta, center, self.cfg.shape, self.knowledge.known)
        self.knowledge.add_rows(blocks, msg.levels)
        self._replan()

    def next_move(self) -> int:
        """The first move of the current plan (0 UP, 1 DOWN, 2 LEFT, 3 RIGHT)."""
        if self.plan is None or len(self.plan.path) < 2:
            raise RuntimeError("no move: the Seeker has no plan or is at its goal")
        return move_of(self.plan.path[0], self.plan.path[1])
