"""The map suite and the route-step benchmark: their quick modes run and print what they claim."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from protocol.config import CANDIDATE_METHOD, DEFAULT_METHOD
from tools.experiments.suite import (
    FRAMEWORKS,
    criteria,
    format_suite,
    markdown_suite,
    run_suite,
    suite_scenarios,
)
from world.episode import run_config
from world.mapsource import build_map
from world.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "benchmarks"


def test_the_suite_has_every_scenario_the_issue_lists() -> None:
    sources = suite_scenarios()
    names = [load_scenario(s).name for s in sources]
    assert len(sources) >= 8 and names[:2] == ["realistic", "maze"]
    assert {"maze-tree", "maze-loops", "arena", "den312d", "den020d", "turtlebot3"} <= set(names)
    assert sum(n.startswith("realistic-s") for n in names) >= 3
    for s in sources:  # each one is valid, and its map ships in the repository
        scen = load_scenario(s)
        run_config(scen, "as")
        if scen.map.file is not None:
            assert Path(scen.map.file).resolve().is_relative_to(REPO / "benchmarks" / "suite")
        if scen.map.generator == "realistic":
            assert scen.map.seed != 52 or scen.name == "realistic"


def test_every_shipped_map_names_its_origin_and_licence() -> None:
    maps = REPO / "benchmarks" / "suite" / "maps"
    sources = (maps / "SOURCES.md").read_text()
    shipped = [f.name for f in maps.iterdir() if f.name != "SOURCES.md"]
    assert shipped and all(f"`{name}`" in sources for name in shipped)


def test_suite_quick_runs_every_variant_on_the_same_simulations(capsys) -> None:
    maze = str(REPO / "benchmarks" / "suite" / "maze-tree.toml")
    rows = run_suite([maze], 1, max_steps=30, route_len=8)
    fw = rows[0]["frameworks"]
    assert set(fw) == set(FRAMEWORKS) and rows[0]["seconds"] > 0
    assert all(0 <= fw[v]["r_bits"] < 1 for v in FRAMEWORKS if v.startswith("AS"))
    text = format_suite(rows)
    assert "maze-tree" in text and "AS:guarded" in text and "r_oracle" in text
    table = markdown_suite(rows)
    assert table.count("\n") == 2 and "| maze-tree | 1 |" in table


def test_the_default_method_stays_paper_and_the_suite_compares_guarded_with_it() -> None:
    assert DEFAULT_METHOD == "paper" and load_scenario("maze").method == "paper"
    assert CANDIDATE_METHOD == "guarded"
    assert FRAMEWORKS == ("FI", "AS:paper", "AS:guarded", "U")


def _row(name: str, **r_oracle_bits_time: tuple[float, float, float]) -> dict:
    fw = {
        f.replace("_", ":"): {"r_oracle": o, "r_bits": b, "r_time": t}
        for f, (o, b, t) in r_oracle_bits_time.items()
    }
    return {"scenario": name, "frameworks": fw}


def test_criteria_fail_where_the_default_loses() -> None:
    ok = _row(
        "maze",
        FI=(1.5, 1, 1.0),
        AS_paper=(1.7, 0.5, 1.1),
        AS_guarded=(1.6, 0.4, 1.05),
        U=(2, 0, 1.3),
    )
    assert all(criteria(ok).values()) and len(criteria(ok)) == 5
    worse_than_u = _row(
        "x", FI=(1.5, 1, 1), AS_paper=(1.7, 0.5, 1), AS_guarded=(1.8, 0.4, 1), U=(1.75, 0, 1)
    )
    assert criteria(worse_than_u) == {
        "r_oracle <= U": False,
        "r_oracle <= paper": False,
        "r_bits <= paper": True,
    }
    dear = _row(
        "realistic", FI=(1, 1, 1), AS_paper=(1, 0.3, 1.1), AS_guarded=(1, 0.5, 1.1), U=(2, 0, 2)
    )
    failed = {k for k, v in criteria(dear).items() if not v}
    assert failed == {"r_bits <= paper", "r_bits <= 0.45"}


@pytest.mark.slow
def test_seed_scan_finds_the_built_in_map_worst_for_u() -> None:
    """Seed 52 is the built-in map: U's ratio there is the README's r_oracle of U (6.141)."""
    import numpy as np

    from tools.experiments.seeds import on_seed, scan
    from world.mapsource import build_map

    rows = scan([52, 50])
    assert [r["seed"] for r in rows] == [52, 50]  # worst first
    assert rows[0]["u_ratio"] == pytest.approx(6.141, abs=5e-4)
    v = on_seed(load_scenario("realistic"), 3)  # the built-in start is a wall on seed 3
    truth = np.asarray(build_map(v.map))
    assert v.map.seed == 3 and truth[v.seeker_start] <= v.epsilon and truth[v.goal] <= v.epsilon
    assert v.seeker_start != load_scenario("realistic").seeker_start


def test_seed_table_prints_mean_and_spread_per_framework(monkeypatch, capsys) -> None:
    """The ten-seed table's summary is the mean and standard deviation over seeds of each seed's
    figures (the experiment itself is replaced by fixed figures: the arithmetic is checked)."""
    import tools.experiments.seeds as seeds
    from tools.cli import main

    figures = {40: (1.2, 2.0, 0.3), 41: (1.4, 3.0, 0.5)}  # r_time, r_oracle, r_bits of AS

    def fake_tables(results, frameworks):
        r_time, r_oracle, r_bits = figures[results]
        fw = {f: {"r_time": r_time, "r_oracle": r_oracle} for f in frameworks}
        fw["AS"]["r_bits"] = r_bits
        return {"rows": [], "frameworks": fw}

    monkeypatch.setattr(seeds, "run_experiment", lambda scen, *a, **k: scen.map.seed)
    monkeypatch.setattr(seeds, "tables", fake_tables)
    assert main(["seeds", "--table", "--seeds", "40-41", "--sims", "1", "--jobs", "1"]) == 0
    out = capsys.readouterr().out
    assert "2 map seeds x 1 simulations" in out
    assert "   1.300 ±0.10" in out  # r_time: mean 1.3, spread 0.1
    assert "   2.500 ±0.50" in out and "   0.400 ±0.10" in out  # r_oracle, r_bits


def test_seed_table_columns_stay_apart_with_long_variant_names(monkeypatch, capsys) -> None:
    import tools.experiments.seeds as seeds
    from tools.cli import main

    def fake_tables(results, frameworks):
        fw = {f: {"r_time": 1.0, "r_oracle": 12.345} for f in frameworks}
        for f in frameworks:
            if f.startswith("AS"):
                fw[f]["r_bits"] = 0.25
        return {"rows": [], "frameworks": fw}

    monkeypatch.setattr(seeds, "run_experiment", lambda scen, *a, **k: scen.map.seed)
    monkeypatch.setattr(seeds, "tables", fake_tables)
    fws = "FI,AS:paper,AS:guarded,U"
    argv = ["seeds", "--table", "--seeds", "40", "--sims", "1", "--jobs", "1", "--frameworks", fws]
    assert main(argv) == 0
    out = capsys.readouterr().out.splitlines()
    header = next(ln for ln in out if "FI" in ln and "U" in ln)
    assert header.split() == fws.split(",")  # every name its own column
    row = next(ln for ln in out if ln.split()[:1] == ["40"])
    assert row.split() == ["40"] + ["12.345"] * 4


def test_supporter_view_tells_a_full_view_from_a_blind_one() -> None:
    spec = importlib.util.spec_from_file_location("supporter_view", BENCH / "supporter_view.py")
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    maze = load_scenario("maze")
    size = 2 * max(build_map(maze.map).shape) + 1
    centre = (0, 0)
    # a window over the whole map: the optimistic way is the true best way, open
    everything = maze.replace(supporter_route=(centre,), supporter_window=size)
    blocked, way, best = bench.view(everything)
    assert not blocked and way == best
    # a window of one cell: the Seeker's straight way through the maze's walls looks open
    blind = maze.replace(supporter_route=(centre,), supporter_window=1)
    blocked, way, best = bench.view(blind)
    assert blocked and way < best
