"""The in-process way to run the lockstep loop: both sans-IO agents in this process."""

from __future__ import annotations

import numpy as np

from protocol.config import RunConfig
from protocol.grid import cell_cost
from seeker.agent import SeekerAgent
from seeker.planner import plan
from supporter.agent import SupporterAgent
from world.episode import Episode, Exchange, Window, lockstep, run_config
from world.mapsource import build_map
from world.scenario import Scenario


class InProcessRobots:
    """Both agents in this process, exchanging the encoded bytes directly."""

    def __init__(self, cfg: RunConfig, share_decoder: bool = True) -> None:
        self.seeker = SeekerAgent(cfg)
        self.supporter = SupporterAgent(cfg) if cfg.mode != "u" else None
        if self.supporter is not None and share_decoder:
            # one content-keyed cache for both decoders: the Seeker's decode after θ* is the
            # Supporter's decode of that candidate, so it is a cache hit (same results, less
            # time). Two processes cannot share it: share_decoder=False is their computation.
            self.supporter.decoder = self.seeker.decoder

    def step(
        self, tick: int, seeker: Window, supporter: Window | None, ahead: Window | None = None
    ) -> Exchange:
        """One tick, in order (``ahead`` is of no use to one thread)."""
        path = self.seeker.on_sense(tick, seeker.pos, seeker.values)
        payload = None
        if supporter is not None and self.supporter is not None:
            self.supporter.on_sense(tick, supporter.pos, supporter.values)
            payload = self.supporter.on_path(path).payload
            self.seeker.on_abstraction(payload)
        return Exchange(path if supporter is not None else None, payload, self.seeker.next_move())


def run_episode(scen: Scenario, mode: str = "as", share_decoder: bool = True) -> Episode:
    """One episode in this process (``share_decoder``: see :class:`InProcessRobots`)."""
    cfg = run_config(scen, mode)
    ep = lockstep(scen, cfg, InProcessRobots(cfg, share_decoder))
    ep.oracle_cost = oracle_cost(scen)
    return ep


def oracle_cost(scen: Scenario) -> float:
    """Cost of the optimal path on the true map: the lower bound of every framework."""
    truth = np.asarray(build_map(scen.map))
    return plan(cell_cost(truth, scen.a, scen.epsilon), scen.seeker_start, scen.goal).cost
