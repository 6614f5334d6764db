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
    """Every agent in this process, exchanging the encoded bytes directly, in the tick's order
    (docs/protocol.md, "Teams"): every Seeker senses and plans; every Supporter chooses, for each
    Seeker, against that Seeker's knowledge at the tick's start; the abstractions reach every
    Supporter's mirror and every Seeker in Supporter index order; the Seekers move."""

    def __init__(self, cfg: RunConfig, share_decoder: bool = True) -> None:
        self.cfg = cfg
        self.seekers = [SeekerAgent(cfg, i) for i in range(len(cfg.seekers))]
        self.supporters = [SupporterAgent(cfg, j) for j in range(cfg.supporters)]
        if share_decoder:
            # one content-keyed cache for every decoder: the Seeker's decode after θ* is the
            # Supporter's decode of that candidate, so it is a cache hit (same results, less
            # time). Processes cannot share it: share_decoder=False is their computation.
            for sup in self.supporters:
                sup.decoder = self.seekers[0].decoder
            for sk in self.seekers[1:]:
                sk.decoder = self.seekers[0].decoder

    @property
    def seeker(self) -> SeekerAgent:
        """Seeker 0 (the pair's)."""
        return self.seekers[0]

    @property
    def supporter(self) -> SupporterAgent | None:
        """Supporter 0 (the pair's), None in U mode."""
        return self.supporters[0] if self.supporters else None

    def step(
        self,
        tick: int,
        seekers: dict[int, Window],
        supporters: dict[int, Window],
        ahead: dict[int, Window] | None = None,
    ) -> Exchange:
        """One tick, in order (``ahead`` is of no use to one thread)."""
        paths = {i: self.seekers[i].on_sense(tick, w.pos, w.values) for i, w in seekers.items()}
        got: dict[tuple[int, int], bytes] = {}
        if supporters:
            for j, w in sorted(supporters.items()):
                self.supporters[j].on_sense(tick, w.pos, w.values)
            for i in sorted(seekers):
                for j in sorted(supporters):
                    got[(j, i)] = self.supporters[j].on_path(paths[i], i).payload
                if len(supporters) > 1:
                    for j in sorted(supporters):
                        peers = {k: got[(k, i)] for k in sorted(supporters) if k != j}
                        self.supporters[j].on_peers(i, peers)
                self.seekers[i].on_abstractions([(j, got[(j, i)]) for j in sorted(supporters)])
        return Exchange(
            paths if supporters else {},
            got,
            {i: self.seekers[i].next_move() for i in sorted(seekers)},
        )


def run_episode(scen: Scenario, mode: str = "as", share_decoder: bool = True) -> Episode:
    """One episode in this process (``share_decoder``: see :class:`InProcessRobots`)."""
    cfg = run_config(scen, mode)
    ep = lockstep(scen, cfg, InProcessRobots(cfg, share_decoder))
    for run, best in zip(ep.seekers, oracle_costs(scen), strict=True):
        run.oracle_cost = best
    ep.oracle_cost = sum(r.oracle_cost for r in ep.seekers)
    return ep


def oracle_cost(scen: Scenario) -> float:
    """Cost of the optimal paths on the true map (summed over a team's Seekers): the lower
    bound of every framework."""
    return sum(oracle_costs(scen))


def oracle_costs(scen: Scenario) -> list[float]:
    """Each Seeker's optimal cost on the true map."""
    truth = np.asarray(build_map(scen.map))
    cost = cell_cost(truth, scen.a, scen.epsilon)
    return [plan(cost, s.start, s.goal).cost for s in scen.seekers]
