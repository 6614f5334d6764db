"""The sans-IO nodes, driven message by message without a network, against the in-process run.

The Supporter's node applies a Sense that arrives before its Path at once and prefetches a
decode; a Path that arrives first waits for its Sense. Both orders, and the in-process runner
(which never prefetches), must give the very same bytes.
"""

from __future__ import annotations

import pytest

from protocol import sim
from protocol.config import RunConfig
from protocol.errors import SolverError
from seeker.node import SeekerNode
from supporter.node import SupporterNode
from tools.inprocess import run_episode
from world.episode import Exchange, Window, lockstep, run_config
from world.scenario import Scenario, load_scenario


class NodeRobots:
    """The lockstep's robots as the two nodes, fed in a chosen order."""

    def __init__(self, cfg: RunConfig, sense_first: bool) -> None:
        self.seeker, self.supporter = SeekerNode(cfg), SupporterNode(cfg)
        self.sense_first = sense_first
        self.prefetches = 0
        agent_prefetch = self.supporter.agent.prefetch

        def counted() -> None:
            self.prefetches += 1
            agent_prefetch()

        self.supporter.agent.prefetch = counted  # type: ignore[method-assign]

    def step(self, tick: int, seeker: Window, supporter: Window | None) -> Exchange:
        sense = sim.encode(sim.Sense(tick, seeker.pos, tuple(seeker.values)))
        if supporter is None:
            (out,) = self.seeker.on_message("sense/seeker", sense)
            return Exchange(None, None, sim.decode(out[1]).move)
        theirs = sim.encode(sim.Sense(tick, supporter.pos, tuple(supporter.values)))
        if self.sense_first:
            assert self.supporter.on_message("sense/supporter", theirs) == []
        ((topic, path),) = self.seeker.on_message("sense/seeker", sense)
        assert topic == "path"
        out = self.supporter.on_message("path", path)
        if not self.sense_first:
            assert out == []
            out = self.supporter.on_message("sense/supporter", theirs)
        ((topic, abstraction),) = out
        assert topic == "abstraction"
        ((topic, move),) = self.seeker.on_message("abstraction", abstraction)
        return Exchange(path, abstraction, sim.decode(move).move)


@pytest.fixture(scope="module")
def realistic() -> Scenario:
    return load_scenario("realistic")


@pytest.mark.parametrize("mode", ["as", "fi"])
@pytest.mark.parametrize("sense_first", [True, False])
def test_nodes_in_either_order_send_the_in_process_bytes(
    realistic: Scenario, mode: str, sense_first: bool
) -> None:
    want = run_episode(realistic, mode)
    cfg = run_config(realistic, mode)
    robots = NodeRobots(cfg, sense_first)
    got = lockstep(realistic, cfg, robots)
    assert got.payloads == want.payloads
    assert got.trail == want.trail and got.cost == want.cost
    # prefetch runs exactly when the Sense comes first, once per tick of the route
    assert robots.prefetches == (cfg.t_max if sense_first else 0)


def test_a_failing_prefetch_never_ends_the_run(realistic: Scenario, monkeypatch) -> None:
    """Prefetching is speculative: a solver failure there is dropped, the real choice decides."""
    import supporter.agent

    def broken(*_args: object) -> None:
        raise SolverError("injected")

    monkeypatch.setattr(supporter.agent, "prefetch", broken)
    cfg = run_config(realistic, "as")
    got = lockstep(realistic, cfg, NodeRobots(cfg, sense_first=True))
    assert got.payloads == run_episode(realistic, "as").payloads
