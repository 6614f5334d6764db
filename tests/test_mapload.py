"""A map file as a scenario loads it (world.mapsource): crop, aspect, unknown policy, wall-keeping
resample with its warning, reachability at load time, and Moving AI ``.scen`` pairs."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from tests.real_maps import ARENA, DEN312D, FIXTURES, TURTLEBOT
from tools.experiments.experiment import variant
from world.episode import Episode, run_config
from world.errors import MapError, ScenarioError
from world.maps import load_movingai, resample
from world.mapsource import build_map, load
from world.movingai_scen import read_scen, scen_pairs
from world.reach import components
from world.scenario import load_scenario

SCEN = """
name = "t"
{top}
[map]
{map}
[seeker]
start = {start}
goal = {goal}
window = 3
[supporter]
start = {sup}
route = "RR"
window = 7
"""


def scenario(
    tmp_path: Path,
    map_toml: str,
    start: str = "[1, 1]",
    goal: str = "[2, 2]",
    sup: str = "[3, 3]",
    top: str = "",
) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(SCEN.format(map=map_toml, start=start, goal=goal, sup=sup, top=top))
    return p


def spec(tmp_path: Path, map_toml: str) -> object:
    return load_scenario(scenario(tmp_path, map_toml)).map


LAB = f'file = "{FIXTURES / "lab.yaml"}"'
WALLS = f'file = "{FIXTURES / "walls.map"}"'


# --------------------------------------------------------------------------- crop, aspect, unknown


def test_crop_known_margin_and_explicit(tmp_path: Path) -> None:
    # the mapped room of lab.pgm is rows 6..15, cols 10..29 of a 24x40 image
    assert build_map(spec(tmp_path, LAB + '\ncrop = "known"')).shape == (10, 20)
    loaded = load(spec(tmp_path, LAB + '\ncrop = "known"\ncrop_margin = 2'))
    assert loaded.box == (4, 8, 18, 32) and loaded.truth.shape == (14, 24)
    assert (loaded.truth[:2] == 0.5).all()  # the margin is unknown space, prior
    grid = build_map(spec(tmp_path, LAB + "\ncrop = [6, 10, 16, 30]"))
    assert (grid[0] == 1.0).all() and grid[1, 1] == 0.0
    with pytest.raises(MapError, match=r"crop \[0, 0, 30, 5\].*24x40"):
        build_map(spec(tmp_path, LAB + "\ncrop = [0, 0, 30, 5]"))


def test_crop_known_on_the_turtlebot_map(tmp_path: Path) -> None:
    path = TURTLEBOT
    loaded = load(spec(tmp_path, f'file = "{path}"\ncrop = "known"\nsize = 64'))
    r0, c0, r1, c1 = loaded.box
    assert (r1 - r0) * (c1 - c0) < 0.25 * 384 * 384  # the mapped area is a small part
    assert max(loaded.truth.shape) == 64
    raw = build_map(spec(tmp_path, f'file = "{path}"'))
    outside = np.ones(raw.shape, dtype=bool)
    outside[r0:r1, c0:c1] = False
    assert (raw[outside] == 0.5).all()  # nothing known was cut away


def test_unknown_policy_from_the_scenario(tmp_path: Path) -> None:
    for policy, value in (("prior", 0.5), ("free", 0.0), ("occupied", 1.0)):
        assert build_map(spec(tmp_path, LAB + f'\nunknown = "{policy}"'))[0, 0] == value
    with pytest.raises(ScenarioError, match="map.unknown.*prior, free, occupied"):
        spec(tmp_path, LAB + '\nunknown = "maybe"')


def test_size_is_the_longer_side_and_a_pair_is_exact(tmp_path: Path) -> None:
    den = f'file = "{DEN312D}"'  # 81 rows x 65 columns
    assert build_map(spec(tmp_path, den + "\nsize = 64")).shape == (64, 51)
    assert build_map(spec(tmp_path, den + "\nsize = [40, 60]")).shape == (40, 60)
    assert build_map(spec(tmp_path, LAB + "\nsize = 20")).shape == (12, 20)


# --------------------------------------------------------------------------- resample


@pytest.mark.parametrize("factor", [2, 4])
def test_max_keeps_one_cell_walls_mean_loses_them(
    tmp_path: Path, factor: int, caplog: pytest.LogCaptureFixture
) -> None:
    fine = load_movingai(FIXTURES / "walls.map")
    n = 32 // factor
    coarse = build_map(spec(tmp_path, WALLS + f'\nsize = {n}\nresample = "max"'))
    # every coarse cell is the max of its factor x factor block: a wall cell anywhere walls it
    blocks = fine.reshape(n, factor, n, factor).max(axis=(1, 3))
    np.testing.assert_array_equal(coarse, blocks)
    # the walls survive: the coarse grid has the fine maze's rooms and doors, so the same
    # room-to-room connectivity (one component here) and no shortcut through a wall
    assert (coarse == 1.0).mean() > 0.2
    labels = components(coarse, 0.501)
    assert labels.max() == 1
    pos = 7 // factor  # the first wall row in coarse cells
    assert (coarse[pos, 8 // factor : 15 // factor] == 1.0).all()  # a wall segment, intact
    caplog.set_level(logging.WARNING, logger="commap.maps")
    mean = build_map(spec(tmp_path, WALLS + f"\nsize = {n}"))
    np.testing.assert_allclose(mean, resample(fine, (n, n)))
    if factor == 4:
        assert (mean <= 0.501).mean() == 1.0  # every wall averaged away
        assert any('resample = "max"' in r.getMessage() for r in caplog.records)


# --------------------------------------------------------------------------- reachability


def test_unreachable_goal_is_refused_naming_start_goal_and_the_nearest(tmp_path: Path) -> None:
    grid = np.zeros((10, 10))
    grid[:, 5] = 1.0  # a wall splits the map
    np.save(tmp_path / "split.npy", grid)
    path = scenario(tmp_path, 'file = "split.npy"', start="[2, 1]", goal="[2, 8]")
    with pytest.raises(ScenarioError) as info:
        run_config(load_scenario(path), "as")
    msg = str(info.value)
    assert "seeker.goal [2, 8]" in msg and "seeker.start [2, 1]" in msg
    assert "nearest reachable goal is [2, 4]" in msg


def test_an_episode_through_walls_is_not_reported_as_reached() -> None:
    ep = Episode(mode="as", reached=True, infeasible=3)
    assert ep.outcome == "reached the goal only by crossing 3 infeasible cells"
    assert Episode(mode="as", reached=True).outcome == "reached the goal"


# --------------------------------------------------------------------------- .scen


def test_read_scen_x_is_the_column() -> None:
    problems = read_scen(FIXTURES / "walls.map.scen")
    assert len(problems) == 4
    p = problems[3]  # "1 walls.map 32 32 3 12 29 20 ..." : start x 3, y 12
    assert (p.start, p.goal, p.width, p.height, p.bucket) == ((12, 3), (20, 29), 32, 32, 1)


def test_scen_pairs_scaled_to_the_grid_and_used_by_the_experiment(tmp_path: Path) -> None:
    scen = FIXTURES / "walls.map.scen"
    path = scenario(
        tmp_path,
        WALLS + f'\nsize = 16\nresample = "max"\nscen = "{scen}"',
        goal="[13, 13]",
        top='vary = "scen"',
    )
    s = load_scenario(path)
    pairs = scen_pairs(s.map, s.epsilon)
    # file (row 1, col 1) -> (0, 0); (28, 28) -> (14, 14); problem 3 ((0,0)->(5,5) -> (2, 2)) kept
    assert [(p.start, p.goal, p.index) for p in pairs][:2] == [
        ((0, 0), (14, 14), 0),
        ((1, 13), (13, 1), 1),
    ]
    v, drawn = variant(s, 0, 1)
    assert (v.seeker_start, v.goal, drawn["scen_problem"]) == ((1, 13), (13, 1), 1)
    with pytest.raises(ScenarioError, match="only 4 usable"):
        variant(s, 0, 4)


def test_scen_for_another_map_size_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "x.scen"
    bad.write_text("version 1\n0\twalls.map\t64\t64\t1\t1\t2\t2\t1.4\n")
    path = scenario(tmp_path, WALLS + f'\nscen = "{bad}"', top='vary = "scen"')
    s = load_scenario(path)
    with pytest.raises(MapError, match="64x64.*32x32"):
        scen_pairs(s.map, s.epsilon)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("version 2\n", "version 1"),
        ("version 1\n0 a.map 4 4 1 1\n", "9 fields"),
        ("version 1\n0 a.map 4 4 9 1 1 1 1.0\n", "outside 4x4"),
        ("version 1\n", "no problems"),
    ],
)
def test_bad_scen(tmp_path: Path, text: str, needle: str) -> None:
    (tmp_path / "b.scen").write_text(text)
    with pytest.raises(MapError, match=needle):
        read_scen(tmp_path / "b.scen")


def test_scen_experiment_runs_the_files_pairs(tmp_path: Path) -> None:
    from tools.experiments.experiment import run_experiment

    scen = FIXTURES / "walls.map.scen"
    path = scenario(
        tmp_path,
        WALLS + f'\nsize = 16\nresample = "max"\nscen = "{scen}"',
        goal="[13, 13]",
        top='vary = "scen"',
    )
    (res,) = run_experiment(load_scenario(path), 1, jobs=1)
    assert res.drawn == {"start": [0, 0], "goal": [14, 14], "scen_problem": 0}
    assert all(run["reached"] for run in res.runs.values())


def test_scen_on_the_shipped_arena_map_at_full_and_half_resolution(tmp_path: Path) -> None:
    arena = f'file = "{ARENA}"'
    scen = FIXTURES / "arena.map.scen"  # 3 problems; x is the column
    for size, expected in (("", ((3, 3), (45, 45))), ("\nsize = 25", ((1, 1), (22, 22)))):
        path = scenario(tmp_path, arena + size + f'\nscen = "{scen}"', top='vary = "scen"')
        s = load_scenario(path)
        pairs = scen_pairs(s.map, s.epsilon)
        assert (pairs[0].start, pairs[0].goal) == expected
        assert [p.index for p in pairs] == [0, 1, 2]
