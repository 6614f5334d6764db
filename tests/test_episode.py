"""The lockstep loop in one process: bit laws, mirror consistency, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from protocol.window import window_cells
from tools.experiments.inprocess import InProcessRobots, run_episode
from world.episode import lockstep, run_config, sense_ahead
from world.scenario import load_scenario


@pytest.fixture(scope="module")
def maze():
    return load_scenario("maze").replace(max_steps=120)


def test_payload_bytes_are_padded_paper_bits(maze) -> None:
    cfg = run_config(maze, "as")
    robots = InProcessRobots(cfg)
    ep = lockstep(maze, cfg, robots)
    assert ep.messages == maze.t_max == len(ep.payloads)
    # every payload is ceil(n_θ / 8) bytes, with n_θ as reported by the Supporter
    assert ep.payload_bytes == sum(len(p) for p in ep.payloads)
    assert all(theta < len(cfg.codebook) for theta in ep.thetas)
    assert ep.payload_bytes == sum(-(-b // 8) for b in _bits_per_message(maze, "as"))


def _bits_per_message(scen, mode) -> list[int]:
    cfg = run_config(scen, mode)
    robots = InProcessRobots(cfg)
    bits: list[int] = []
    assert robots.supporter is not None
    original = robots.supporter.on_path

    def spy(payload: bytes, seeker: int = 0):
        sent = original(payload, seeker)
        bits.append(sent.bits)  # what the Supporter says it sent
        return sent

    robots.supporter.on_path = spy  # type: ignore[method-assign]
    ep = lockstep(scen, cfg, robots)
    assert sum(bits) == ep.paper_bits
    return bits


def test_fi_sends_every_new_cell_once(maze) -> None:
    """FI bits = n_m × (cells of the Supporter's windows the Seeker had not measured or been sent)."""
    ep = run_episode(maze, "fi")
    cfg = run_config(maze, "fi")
    shape = cfg.shape
    known = np.zeros(shape[0] * shape[1], dtype=bool)
    expected = 0
    for t, pos in enumerate(ep.trail[: maze.t_max]):
        known[window_cells(pos, maze.seeker_window, shape)] = True
        if t < len(ep.payloads):
            window = window_cells(maze.supporter_route[t], maze.supporter_window, shape)
            new = window[~known[window]]
            expected += new.size
            known[new] = True
    assert ep.paper_bits == cfg.n_m * expected
    assert cfg.codebook.index_bits == 4 and run_config(maze, "fi").active_codebook.index_bits == 0


def test_as_sends_fewer_bits_than_fi(maze) -> None:
    assert run_episode(maze, "as").paper_bits < run_episode(maze, "fi").paper_bits


def test_mirror_equals_seeker_knowledge(maze) -> None:
    cfg = run_config(maze, "as")
    robots = InProcessRobots(cfg)
    lockstep(maze.replace(max_steps=maze.t_max), cfg, robots)
    seeker, mirror = robots.seeker.knowledge, robots.supporter.mirror  # type: ignore[union-attr]
    # the mirror learns of the Seeker's last window only from the next path; compare before it
    assert np.array_equal(seeker.rows.cells, mirror.rows.cells)
    assert np.array_equal(seeker.rows.levels, mirror.rows.levels)
    assert np.array_equal(seeker.known & mirror.known, mirror.known)


def test_same_seed_same_episode(maze) -> None:
    a, b = run_episode(maze, "as"), run_episode(maze, "as")
    assert a.trail == b.trail and a.payloads == b.payloads and a.cost == b.cost


def test_uninformed_sends_nothing_and_reaches(maze) -> None:
    ep = run_episode(maze.replace(max_steps=1000), "u")
    assert ep.paper_bits == ep.messages == ep.path_bits == 0
    assert ep.reached and ep.cost >= ep.oracle_cost - 1e-12


def test_costs_are_true_costs_of_the_trail(maze) -> None:
    from seeker.planner import cell_cost, path_cost
    from world.mapsource import build_map

    ep = run_episode(maze, "fi")
    truth = np.asarray(build_map(maze.map))
    assert ep.cost == pytest.approx(path_cost(cell_cost(truth, maze.a, maze.epsilon), ep.trail))
    assert ep.trail[-1] == maze.goal and ep.reached


def test_sense_ahead_only_for_a_tick_that_surely_comes() -> None:
    """The world may send the Supporter's Sense of tick t+1 early only if tick t+1 will happen
    whatever the Seeker's move, and the Supporter still senses then."""
    scen = load_scenario("realistic")
    cfg = run_config(scen, "as")
    g = cfg.goal
    far = [((g[0] - 3, g[1] - 3), g)]
    assert sense_ahead(cfg, 5, far, scen.max_steps) == 6
    for next_to_goal in ((g[0] - 1, g[1]), (g[0], g[1] + 1)):
        near = [(next_to_goal, g)]
        assert sense_ahead(cfg, 5, near, scen.max_steps) is None  # the move may end it
        # a team's tick comes while one Seeker still going is far from its goal
        assert sense_ahead(cfg, 5, [*near, *far], scen.max_steps) == 6
    assert sense_ahead(cfg, cfg.t_max - 2, far, scen.max_steps) == cfg.t_max - 1
    assert sense_ahead(cfg, cfg.t_max - 1, far, scen.max_steps) is None  # the route has ended
    assert sense_ahead(cfg, 5, far, 6) is None  # tick 6 is past the step cap
    assert sense_ahead(run_config(scen, "u"), 5, far, scen.max_steps) is None
