"""The checked ranges of the scenario keys (world/bounds.py): the table covers real keys, each
bound is enforced with a line naming the key, and the planner's bound on ``a`` is the one that
makes its path extraction end."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from protocol.grid import TIE_TOL
from tools.experiments.inprocess import run_episode
from world import bounds
from world.errors import ScenarioError
from world.scenario import KEYS, MAP_GENERATOR_OPTIONS, load_scenario

from .fuzz_files import MAZE


def _scen(tmp: Path, old: str, new: str) -> Path:
    assert old in MAZE
    p = tmp / "s.toml"
    p.write_text(MAZE.replace(old, new))
    return p


def test_every_range_is_of_a_real_key() -> None:
    for key in bounds.RANGES:
        section, _, name = key.partition(".")
        assert name in KEYS["" if section == "scenario" else section], key
    options = {k for table in bounds.GENERATOR_OPTIONS.values() for k in table}
    assert options == set(MAP_GENERATOR_OPTIONS)


@pytest.mark.parametrize(
    ("old", "new", "says"),
    [
        ("seed = 0", "seed = -1", "scenario.seed = -1 is outside [0, 9223372036854775807]"),
        ("max_steps = 300", "max_steps = 0", "scenario.max_steps = 0 is outside [1, 1000000]"),
        ("window = 3", "window = 33", "seeker.window = 33 is outside [3, 31]"),
        ("window = 7", "window = 1", "supporter.window = 1 is outside [3, 31]"),
        ("lambda0 = 0.001", "lambda0 = 1e9", "encoder.lambda0 = 1000000000.0 is outside"),
        ("n_m = 12", "n_m = 64", "encoder.n_m = 64 is outside [1, 32]"),
        ("sigma = 3.33", "sigma = 0.0", "encoder.sigma = 0.0 is outside [0.001, 1e+06]"),
        ("epsilon = 0.501", "epsilon = 1.5", "planner.epsilon = 1.5 is outside [0, 1]"),
        (
            "size = 21",
            "size = [21, -4]",
            "s.toml: map.size [21, -4]: a map of 21x-4 cells has no cell",
        ),
        ("loops = 0.1", 'loops = "many"', "map.loops must be a number"),
        ("loops = 0.1", "clutter = 1.0", "map.clutter is not an option of the maze generator"),
    ],
)
def test_a_value_out_of_range_is_one_line_naming_the_key(
    tmp_path: Path, old: str, new: str, says: str
) -> None:
    with pytest.raises(ScenarioError) as exc:
        scen = load_scenario(_scen(tmp_path, old, new))
        run_episode(scen, "as")  # the generator's checks run when the map is built
    assert says in str(exc.value) and "\n" not in str(exc.value), str(exc.value)


def test_a_route_longer_than_a_hello_carries_is_refused_before_it_is_built(
    tmp_path: Path,
) -> None:
    long = "R" * (bounds.MAX_ROUTE + 1)
    with pytest.raises(ScenarioError, match=r"supporter.route has 65537 moves, over the 65536"):
        load_scenario(_scen(tmp_path, 'route = "DDDDDDDDRRRRRRRR"', f'route = "{long}"'))


def test_min_a_is_the_planners_tie_bound() -> None:
    n = 64 * 64
    t = TIE_TOL * n
    assert bounds.min_a(n, 0.501) == pytest.approx(t * 0.501 / (1 - t))
    assert bounds.min_a(4, 0.0) == TIE_TOL  # a move costs more than the absolute tolerance
    assert bounds.min_a(bounds.MAX_RUN_CELLS, 1.0) < 0.025  # the paper's a on the largest map
    assert bounds.min_a(2 * int(1 / TIE_TOL), 0.5) == math.inf


def test_just_above_the_bound_the_planner_extracts_every_path(tmp_path: Path) -> None:
    a = 1.05 * bounds.min_a(21 * 21, 0.501)
    ep = run_episode(load_scenario(_scen(tmp_path, "a = 0.025", f"a = {a!r}")), "as")
    assert ep.steps >= 36  # it moved (at least the maze's shortest way), and ended
    below = 0.95 * bounds.min_a(21 * 21, 0.501)
    with pytest.raises(ScenarioError, match="planner.a = .* must be > 2.21e-07 on a 21x21 map"):
        run_episode(load_scenario(_scen(tmp_path, "a = 0.025", f"a = {below!r}")), "as")
