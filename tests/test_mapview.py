"""``commap map`` (the preview picture and --ascii), ``commap scenario new``, and the run's
report of an episode that crossed infeasible cells."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.real_maps import FIXTURES, MAPS
from tools import cli
from world.episode import Episode, run_config
from world.mapsource import build_map
from world.reach import components
from world.scenario import load_scenario


def test_preview_png_is_drawn_at_its_size(tmp_path: Path) -> None:
    out = tmp_path / "m.png"
    assert cli.main(["map", "maze", "--out", str(out)]) == 0
    with Image.open(out) as im:
        width, height = im.size
        pixels = np.asarray(im.convert("RGB")).astype(int)
    assert 400 < width < 1400 and 400 < height < 1000
    # not a blank canvas: the maze's black walls and the route's, start's and goal's colours
    assert (pixels.sum(axis=2) == 0).mean() > 0.05
    colours = {tuple(c) for c in pixels.reshape(-1, 3)[::7].tolist()}
    assert len(colours) > 20
    red = (pixels[..., 0] > 180) & (pixels[..., 1] < 80) & (pixels[..., 2] < 80)
    assert red.sum() > 20  # the goal star


def test_ascii_has_coordinates_walls_and_markers(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["map", "maze", "--ascii"]) == 0
    lines = capsys.readouterr().out.splitlines()
    grid = [ln for ln in lines if ln[:2].strip().isdigit() and len(ln) == 33]
    assert len(grid) == 30
    assert grid[1].startswith(" 1 #S")  # maze.toml: start [1, 1], walls around
    assert grid[27][3 + 27] == "G"
    assert grid[5][3 + 19] == "B"
    truth = build_map(load_scenario("maze").map)
    assert grid[0][3:] == "".join("#" if v > 0.501 else "." for v in truth[0])


@pytest.mark.parametrize(
    ("rel", "extra"),
    [("turtlebot3_world.yaml", ["--crop", "known"]), ("den312d.map", [])],
)
def test_scenario_new_writes_a_runnable_scenario(
    tmp_path: Path, rel: str, extra: list[str]
) -> None:
    out = tmp_path / "my.toml"
    args = ["scenario", "new", str(MAPS / rel), "--size", "64", "--out", str(out)]
    assert cli.main(args + extra) == 0
    doc = tomllib.loads(out.read_text())
    assert doc["map"]["size"] == 64 and "#" in out.read_text()  # annotated
    scen = load_scenario(out)
    run_config(scen, "as")  # valid: inside, feasible, reachable
    truth = build_map(scen.map)
    assert max(truth.shape) == 64
    far = abs(scen.seeker_start[0] - scen.goal[0]) + abs(scen.seeker_start[1] - scen.goal[1])
    assert far >= 40
    # the Supporter's route crosses the Seeker's optimal path
    from seeker.planner import cell_cost, plan

    way = set(plan(cell_cost(truth, scen.a, scen.epsilon), scen.seeker_start, scen.goal).path)
    assert way & set(scen.supporter_route)
    labels = components(truth, scen.epsilon)
    assert labels[scen.seeker_start] == labels[scen.goal] != 0
    assert cli.main(args) == 64  # never overwrites without --force: a usage error (issue 24)


def test_scenario_new_picks_up_a_scen_beside_the_map(tmp_path: Path) -> None:
    for name in ("walls.map", "walls.map.scen"):
        (tmp_path / name).write_bytes((FIXTURES / name).read_bytes())
    out = tmp_path / "w.toml"
    assert (
        cli.main(
            ["scenario", "new", str(tmp_path / "walls.map"), "--size", "32", "--out", str(out)]
        )
        == 0
    )
    scen = load_scenario(out)
    assert scen.vary == "scen" and scen.map.scen == str(tmp_path / "walls.map.scen")


def test_unreachable_run_is_refused_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    grid = np.zeros((10, 10))
    grid[:, 5] = 1.0
    np.save(tmp_path / "split.npy", grid)
    scen = tmp_path / "s.toml"
    scen.write_text(
        'name = "split"\n[map]\nfile = "split.npy"\n[seeker]\nstart = [2, 1]\ngoal = [2, 8]\n'
        'window = 3\n[supporter]\nstart = [3, 3]\nroute = "RR"\nwindow = 7\n'
    )
    assert cli.main(["run", "--scenario", str(scen)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "nearest reachable goal is [2, 4]" in err
    assert cli.main(["map", str(scen), "--ascii"]) == 1  # drawn, but said it cannot run


def test_run_through_walls_exits_4(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def fake(scen: object, mode: str) -> Episode:
        return Episode(mode=mode, reached=True, steps=5, cost=3.0, oracle_cost=1.0, infeasible=2)

    monkeypatch.setattr("tools.experiments.inprocess.run_episode", fake)
    assert cli.main(["run", "--scenario", "maze"]) == 4
    assert "reached the goal only by crossing 2 infeasible cells" in capsys.readouterr().out


def test_map_never_draws_over_a_file_or_into_a_directory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "m.png"
    out.write_bytes(b"mine")
    assert cli.main(["map", "maze", "--out", str(out)]) == 64
    assert out.read_bytes() == b"mine"  # checked before any work, nothing written
    assert cli.main(["map", "maze", "--out", str(tmp_path)]) == 64
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"commap map: error: {out} exists; give another path, or --force to replace it",
        f"commap map: error: {tmp_path} is a directory; give a file path",
    ]
    assert cli.main(["map", "maze", "--out", str(out), "--force"]) == 0
    assert Image.open(out).size[0] > 100
