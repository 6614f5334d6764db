"""The sans-IO nodes, driven message by message without a network, against the in-process run.

The Supporter's node applies a Sense that arrives before its Path at once and speculates, one
unit of work per ``idle()`` call, until the Path comes; a Path that arrives first waits for its
Sense. Both orders, any amount of speculation, and the in-process runner (which never
speculates) must give the very same bytes.
"""

from __future__ import annotations

import numpy as np
import pytest

from protocol import control
from protocol.config import RunConfig
from protocol.errors import SolverError
from protocol.knowledge import Knowledge
from seeker.node import SeekerNode
from supporter.agent import SupporterAgent
from supporter.node import SupporterNode
from tools.experiments.inprocess import run_episode
from world.episode import Exchange, PairRobots, Window, lockstep, run_config
from world.scenario import Scenario, load_scenario


class NodeRobots(PairRobots):
    """The lockstep's robots as the two nodes, fed in a chosen order; with the Sense first, the
    Supporter's node gets ``idle_steps`` calls of idle work (None: until it has none left).

    With ``send_ahead``, the Supporter's next Sense is delivered as the world sends it: as soon
    as the Supporter has answered, before the Seeker gets the abstraction. Every tick, the
    Supporter's mirror is checked against an agent that never speculates.
    """

    def __init__(
        self,
        cfg: RunConfig,
        sense_first: bool,
        idle_steps: int | None = 0,
        send_ahead: bool = False,
    ) -> None:
        self.seeker, self.supporter = SeekerNode(cfg), SupporterNode(cfg)
        self.twin = SupporterAgent(cfg)
        self.sense_first, self.idle_steps, self.send_ahead = sense_first, idle_steps, send_ahead
        self.sensed_ahead = -1
        self.idle_calls = 0

    def _idle(self) -> None:
        for _ in range(10_000 if self.idle_steps is None else self.idle_steps):
            if not self.supporter.idle():
                break
            self.idle_calls += 1

    def pair_step(
        self, tick: int, seeker: Window, supporter: Window | None, ahead: Window | None = None
    ) -> Exchange:
        sense = control.encode(control.Sense(tick, seeker.pos, tuple(seeker.values)))
        if supporter is None:
            (out,) = self.seeker.on_message("sense/seeker", sense)
            return Exchange.of_pair(None, None, control.decode(out[1]).move)
        theirs = control.encode(control.Sense(tick, supporter.pos, tuple(supporter.values)))
        if self.sense_first and self.sensed_ahead != tick:
            assert self.supporter.on_message("sense/supporter", theirs) == []
        if self.sense_first:
            self._idle()
        assert not self.seeker.idle()
        ((topic, path),) = self.seeker.on_message("sense/seeker", sense)
        assert topic == "path"
        out = self.supporter.on_message("path", path)
        if not self.sense_first:
            assert out == []
            out = self.supporter.on_message("sense/supporter", theirs)
        assert not self.supporter.idle()  # the Path ends the speculation
        ((topic, abstraction),) = out
        assert topic == "abstraction"
        self.twin.on_sense(tick, supporter.pos, supporter.values)
        assert self.twin.on_path(path).payload == abstraction
        assert_same_knowledge(self.supporter.agent.mirror, self.twin.mirror)
        if self.send_ahead and ahead is not None:
            early = control.encode(control.Sense(tick + 1, ahead.pos, tuple(ahead.values)))
            assert self.supporter.on_message("sense/supporter", early) == []
            self.sensed_ahead = tick + 1
            self._idle()  # the Supporter speculates while the Seeker decodes and moves
        ((topic, move),) = self.seeker.on_message("abstraction", abstraction)
        return Exchange.of_pair(path, abstraction, control.decode(move).move)


def assert_same_knowledge(a: Knowledge, b: Knowledge) -> None:
    assert np.array_equal(a.fixed, b.fixed) and np.array_equal(a.known, b.known)
    assert np.array_equal(a.values, b.values, equal_nan=True)
    ra, rb = a.rows, b.rows
    assert np.array_equal(ra.ptr, rb.ptr) and np.array_equal(ra.cells, rb.cells)
    assert np.array_equal(ra.levels, rb.levels)


@pytest.fixture(scope="module")
def realistic() -> Scenario:
    return load_scenario("realistic")


@pytest.mark.parametrize("idle_steps", [0, 2, None])
def test_a_sense_sent_ahead_changes_no_byte(realistic: Scenario, idle_steps: int | None) -> None:
    """The world's order: the Supporter's next Sense as soon as it has answered; the Supporter
    speculates over the next tick while the Seeker decodes, moves and plans."""
    want = run_episode(realistic, "as")
    cfg = run_config(realistic, "as")
    robots = NodeRobots(cfg, True, idle_steps, send_ahead=True)
    got = lockstep(realistic, cfg, robots)
    assert got.payloads == want.payloads and got.trail == want.trail
    assert robots.sensed_ahead == cfg.t_max - 1  # every Sense but the first went out ahead


@pytest.mark.parametrize("mode", ["as", "fi"])
@pytest.mark.parametrize(
    ("sense_first", "idle_steps"), [(False, 0), (True, 0), (True, 1), (True, 3), (True, None)]
)
def test_nodes_in_either_order_send_the_in_process_bytes(
    realistic: Scenario, mode: str, sense_first: bool, idle_steps: int | None
) -> None:
    want = run_episode(realistic, mode)
    cfg = run_config(realistic, mode)
    robots = NodeRobots(cfg, sense_first, idle_steps)
    got = lockstep(realistic, cfg, robots)
    assert got.payloads == want.payloads
    assert got.trail == want.trail and got.cost == want.cost
    if mode == "as" and idle_steps != 0:
        assert robots.idle_calls >= cfg.t_max  # it did speculate


def _solves_in_on_path(
    scen: Scenario, idle_steps: int | None, monkeypatch
) -> tuple[int, list[bytes]]:
    import protocol.decoder
    import supporter.agent

    calls, inside = [0], [False]
    real_solve, real_on_path = (
        protocol.decoder.solve_component,
        supporter.agent.SupporterAgent.on_path,
    )

    def solve(*args):
        calls[0] += inside[0]
        return real_solve(*args)

    cfg = run_config(scen, "as")
    robots = NodeRobots(cfg, True, idle_steps)

    def on_path(self, payload, seeker=0):
        inside[0] = self is robots.supporter.agent  # not the twin that checks it
        try:
            return real_on_path(self, payload, seeker)
        finally:
            inside[0] = False

    monkeypatch.setattr(protocol.decoder, "solve_component", solve)
    monkeypatch.setattr(supporter.agent.SupporterAgent, "on_path", on_path)
    ep = lockstep(scen, cfg, robots)
    monkeypatch.undo()
    return calls[0], ep.payloads


def test_speculation_takes_the_work_off_the_path(realistic: Scenario, monkeypatch) -> None:
    """With time to finish, speculation leaves on_path almost no QP to solve (the guess of the
    Seeker's position misses on a few ticks), and the bytes do not change."""
    cold, want = _solves_in_on_path(realistic, 0, monkeypatch)
    warm, got = _solves_in_on_path(realistic, None, monkeypatch)
    assert got == want
    print(f"QPs solved in on_path: {cold} without speculation, {warm} with")
    assert cold > 100 and warm < cold / 5, (cold, warm)


def test_a_failing_speculation_never_ends_the_run(realistic: Scenario, monkeypatch) -> None:
    """Speculating is optional work: a solver failure there is dropped, the real choice decides."""
    import supporter.agent

    def broken(*_args: object) -> None:
        raise SolverError("injected")

    monkeypatch.setattr(supporter.agent, "decode_all", broken)
    cfg = run_config(realistic, "as")
    got = lockstep(realistic, cfg, NodeRobots(cfg, sense_first=True, idle_steps=None))
    assert got.payloads == run_episode(realistic, "as").payloads
