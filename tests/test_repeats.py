"""Repeats after an outage, sans-IO: every message delivered again, and every Sense sent again,
is answered with the bytes of the first time and applied once; the run is the unbroken one.
"""

from __future__ import annotations

import numpy as np
import pytest

from protocol import control
from protocol.config import RunConfig
from protocol.errors import DecodeError
from protocol.window import window_cells
from seeker.node import SeekerNode
from supporter.agent import SupporterAgent
from supporter.node import SupporterNode
from tools.experiments.inprocess import run_episode
from world.episode import Exchange, PairRobots, Window, lockstep, run_config
from world.mapsource import build_map
from world.scenario import Scenario, load_scenario

from .procs import SMALL_SCENARIO
from .test_nodes import assert_same_knowledge


class RepeatingRobots(PairRobots):
    """The nodes, with the world sending each tick's Senses twice and every robot message
    delivered twice (the second copy after the first has been answered)."""

    def __init__(self, cfg: RunConfig) -> None:
        self.seeker, self.supporter = SeekerNode(cfg), SupporterNode(cfg)
        self.twin = SupporterAgent(cfg)

    def pair_step(
        self, tick: int, seeker: Window, supporter: Window | None, ahead: Window | None = None
    ) -> Exchange:
        sense = control.encode(control.Sense(tick, seeker.pos, tuple(seeker.values)))
        if supporter is None:
            (out,) = self.seeker.on_message("sense/seeker", sense)
            assert self.seeker.on_message("sense/seeker", sense) == [out]  # the same Move again
            return Exchange.of_pair(None, None, control.decode(out[1]).move)
        theirs = control.encode(control.Sense(tick, supporter.pos, tuple(supporter.values)))
        assert self.supporter.on_message("sense/supporter", theirs) == []
        assert self.supporter.on_message("sense/supporter", theirs) == []  # waiting: dropped
        ((_, path),) = self.seeker.on_message("sense/seeker", sense)
        assert self.seeker.out_tick == tick
        assert self.seeker.on_message("sense/seeker", sense) == [("path", path)]
        ((_, abstraction),) = self.supporter.on_message("path", path, tick)
        assert self.supporter.out_tick == tick
        again = [("abstraction", abstraction)]
        assert self.supporter.on_message("path", path, tick) == again
        assert self.supporter.on_message("sense/supporter", theirs) == again
        self.twin.on_sense(tick, supporter.pos, supporter.values)
        assert self.twin.on_path(path).payload == abstraction
        assert_same_knowledge(self.supporter.agent.mirror, self.twin.mirror)
        ((_, move),) = self.seeker.on_message("abstraction", abstraction, tick)
        # the Supporter's mirror holds what the Seeker knows: the same cells and the same rows
        mirror, known = self.supporter.agent.mirror, self.seeker.agent.model.knowledge
        assert np.array_equal(mirror.known, known.known)
        assert np.array_equal(mirror.rows.cells, known.rows.cells)
        assert np.array_equal(mirror.rows.levels, known.rows.levels)
        assert self.seeker.on_message("abstraction", abstraction, tick) == [("move", move)]
        assert self.seeker.on_message("sense/seeker", sense) == [("path", path), ("move", move)]
        if tick > 0:  # an earlier tick's copies are dropped
            assert self.seeker.on_message("abstraction", self.last, tick - 1) == []
            assert self.supporter.on_message("path", self.last_path, tick - 1) == []
        self.last, self.last_path = abstraction, path
        return Exchange.of_pair(path, abstraction, control.decode(move).move)


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> Scenario:
    p = tmp_path_factory.mktemp("repeats") / "small.toml"
    p.write_text(SMALL_SCENARIO)
    return load_scenario(p)


def test_repeats_change_nothing(small: Scenario) -> None:
    ref = run_episode(small, "as")
    cfg = run_config(small, "as")
    robots = RepeatingRobots(cfg)
    ep = lockstep(small, cfg, robots)
    assert ep.payloads == ref.payloads and ep.trail == ref.trail and ep.cost == ref.cost
    assert robots.seeker.repeats > 0 and robots.supporter.repeats > 0


def test_a_different_second_abstraction_is_refused(small: Scenario) -> None:
    cfg = run_config(small, "as")
    seeker, supporter = SeekerNode(cfg), SupporterNode(cfg)
    flat = np.asarray(build_map(small.map)).ravel()
    own = flat[window_cells(cfg.seeker_start, cfg.seeker_window, cfg.shape)]
    ((_, path),) = seeker.on_message(
        "sense/seeker", control.encode(control.Sense(0, cfg.seeker_start, tuple(own)))
    )
    pos = cfg.supporter_route[0]
    theirs = flat[window_cells(pos, cfg.supporter_window, cfg.shape)]
    supporter.on_message("sense/supporter", control.encode(control.Sense(0, pos, tuple(theirs))))
    ((_, abstraction),) = supporter.on_message("path", path, 0)
    seeker.on_message("abstraction", abstraction, 0)
    with pytest.raises(DecodeError, match="a second, different abstraction"):
        seeker.on_message("abstraction", abstraction + b"\x00", 0)
