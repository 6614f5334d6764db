"""Counting as the paper counts: tests a wrong program fails (accumulated cost, FI's bits,
the encoder's tie rule, the planner's treatment of measured walls)."""

from __future__ import annotations

import numpy as np
import pytest

from protocol.codebook import Codebook, load_codebook
from protocol.decoder import Decoder
from protocol.knowledge import Knowledge
from protocol.window import window_cells
from seeker.planner import planning_cost
from supporter.encoder import choose
from supporter.weights import path_weights
from tools.experiments.inprocess import run_episode
from world.episode import Exchange, fi_equivalent_bits, lockstep, run_config
from world.scenario import load_scenario, scenario_from_dict


class _Scripted:
    """Robots that ignore everything and make the given moves (for the world's bookkeeping)."""

    def __init__(self, moves: list[int]) -> None:
        self.moves = moves

    def step(self, tick: int, seekers: dict, supporters: dict, ahead: dict) -> Exchange:
        return Exchange.of_pair(None, None, self.moves[tick])


def test_accumulated_cost_is_the_entered_cells_not_the_left_ones(tmp_path) -> None:
    """Free cells of different values along a row: eq. ``acc_cost`` sums x + a of each cell
    entered (the start is already paid for); summing the cells left would give another total."""
    grid = np.zeros((9, 9))
    grid[4, :] = np.linspace(0.0, 0.4, 9)  # cheap at the start, dear at the goal
    np.save(tmp_path / "ramp.npy", grid)
    doc = {
        "map": {"file": "ramp.npy"},
        "seeker": {"start": [4, 0], "goal": [4, 4], "window": 3},
        "supporter": {"start": [0, 0], "route": "R", "window": 7},
        "encoder": {"codebook": "default"},
    }
    scen = scenario_from_dict(doc, "ramp", base=tmp_path)
    cfg = run_config(scen, "u")
    ep = lockstep(scen, cfg, _Scripted([3, 3, 3, 3]))  # RIGHT four times
    entered = sum(grid[4, c] + scen.a for c in (1, 2, 3, 4))
    left = sum(grid[4, c] + scen.a for c in (0, 1, 2, 3))
    assert ep.reached and ep.steps == 4 and ep.trail == [(4, c) for c in range(5)]
    assert ep.cost == pytest.approx(entered) and abs(entered - left) > 0.1


def test_fi_equivalent_bits_equal_a_real_fi_episode_on_its_trail() -> None:
    """What the recording tools call "FI's bits" is what FI really sends along the same trail."""
    maze = load_scenario("maze").replace(max_steps=120)
    ep = run_episode(maze, "fi")
    cfg = run_config(maze, "fi")
    assert ep.paper_bits > 0 and ep.messages == maze.t_max
    assert fi_equivalent_bits(cfg, ep.trail, ep.messages) == ep.paper_bits
    # and tick by tick: every prefix of the trail gives FI's bits so far
    assert fi_equivalent_bits(cfg, ep.trail, 10) == sum(
        _cells_in(p) * cfg.n_m for p in ep.payloads[:10]
    )


def _cells_in(payload: bytes) -> int:
    return len(payload) * 8 // 12  # FI: n_i = 0, 12 bits per value; at most 7 padding bits


def test_an_exact_tie_between_two_templates_goes_to_the_lowest_theta() -> None:
    """Two templates that send the same blocks tie exactly on J; θ* must be the first one, at
    any λ₀ and whichever of them sits where in the codebook."""
    base = load_codebook()
    shape = (16, 16)
    rng = np.random.default_rng(3)
    truth = rng.random(shape).ravel()
    center = (8, 8)
    sensed = np.full(truth.size, np.nan)
    cells = window_cells(center, 7, shape)
    sensed[cells] = truth[cells]
    mirror = Knowledge(shape, 12)
    w = path_weights([(8, c) for c in range(16)], shape, 3.0)
    one = base.templates[9]  # the one-mean template, twice, between others
    for order in ((one, one), (base.templates[5], one, one), (one, one, base.templates[5])):
        cb = Codebook(7, tuple(_renamed(t, i) for i, t in enumerate(order)))
        first = next(i for i, t in enumerate(order) if t is one)
        for lam in (0.0, 1e-3, 1.0):
            got = choose(cb, center, mirror, Decoder(), sensed, w, lam)
            if got.theta in (first, first + 1):
                assert got.theta == first
                assert got.costs[first] == got.costs[first + 1]
        got = choose(cb, center, mirror, Decoder(), sensed, w, 1.0)  # one value is cheapest
        assert got.theta == first


def _renamed(t, i):
    from protocol.codebook import Template

    return Template(f"{t.name}-{i}", t.blocks, t.description)


def test_walls_paper_prices_measured_walls_like_estimated_ones() -> None:
    x = np.array([[0.0, 1.0], [0.6, 0.0]])
    known = np.array([[True, True], [False, True]])
    paper = planning_cost(x, known, 0.025, 0.501, "paper")
    ours = planning_cost(x, known, 0.025, 0.501)
    n = x.size
    assert paper[0, 1] == paper[1, 0] == pytest.approx(n * 0.526)
    assert ours[0, 1] == pytest.approx(n * n * 0.526) and ours[1, 0] == paper[1, 0]
    assert load_scenario("maze").walls == "measured"
    assert run_config(load_scenario("maze").replace(walls="paper"), "as").walls == "paper"


def test_walls_and_method_travel_in_the_hello_only_when_not_the_default() -> None:
    import msgpack

    from protocol import control
    from world.errors import ScenarioError

    maze = load_scenario("maze")
    plain = run_config(maze, "as")
    doc = msgpack.unpackb(control.encode(control.Hello("r1", "seeker", plain)))
    assert "walls" not in doc["config"] and "method" not in doc["config"]
    cfg = run_config(maze.replace(walls="paper", method="route"), "as")
    assert cfg.codebook.templates[-1].blocks == () and len(cfg.codebook) == len(plain.codebook) + 1
    back = control.decode(control.encode(control.Hello("r1", "seeker", cfg)))
    assert isinstance(back, control.Hello) and back.config == cfg
    with pytest.raises(ScenarioError, match="planner.walls"):
        run_config(maze.replace(walls="sometimes"), "as")
    with pytest.raises(ScenarioError, match="encoder.method"):
        run_config(maze.replace(method="best"), "as")
