from __future__ import annotations

import numpy as np
import pytest

import tools.experiments.experiment as experiment
from tools.experiments.experiment import SimResult, run_experiment, tables, variant
from tools.experiments.inprocess import run_episode
from world.scenario import load_scenario


def _sim(i: int, fi: float, as_: float, u: float, bits: tuple[int, int] = (100, 40)) -> SimResult:
    runs = {
        "FI": {"cost": fi, "steps": 1, "reached": True, "paper_bits": bits[0], "payload_bytes": 1},
        "AS": {"cost": as_, "steps": 1, "reached": True, "paper_bits": bits[1], "payload_bytes": 1},
        "U": {"cost": u, "steps": 1, "reached": False, "paper_bits": 0, "payload_bytes": 0},
    }
    return SimResult(i, {}, 1.0, runs)


def test_table_metrics_by_hand() -> None:
    tb = tables([_sim(0, 1.0, 2.0, 4.0), _sim(1, 3.0, 3.0, 3.0), _sim(2, 2.0, 2.0, 1.0, (100, 60))])
    fw = tb["frameworks"]
    assert [fw[f]["neutral"] for f in ("FI", "AS", "U")] == [1, 1, 1]
    # sim 2: FI and AS tie for the highest cost, so it counts for neither (the paper's sums)
    assert (fw["FI"]["failures"], fw["AS"]["failures"], fw["U"]["failures"]) == (0, 0, 1)
    assert tb["paper"]["ties"] == 1 and fw["AS"]["ties"] == 1
    assert fw["U"]["r_time"] == pytest.approx((4.0 + 1.0 + 1.0) / 3)
    assert fw["AS"]["r_time"] == pytest.approx((2.0 + 1.0 + 2.0) / 3)
    assert fw["AS"]["r_bits"] == pytest.approx((0.4 + 0.4 + 0.6) / 3)
    assert fw["U"]["reached"] == 0 and fw["FI"]["r_oracle"] == pytest.approx(2.0)


def test_paper_table_i_sums_hold_for_our_counting() -> None:
    """Table I's shape: 3 lone worsts, 2 ties for the worst, 1 neutral -> failures sum to 3."""
    sims = [
        _sim(0, 1.0, 2.0, 4.0),  # U
        _sim(1, 1.0, 4.0, 2.0),  # AS
        _sim(2, 4.0, 1.0, 2.0),  # FI
        _sim(3, 2.0, 2.0, 1.0),  # FI and AS tie: neither
        _sim(4, 1.0, 3.0, 3.0),  # AS and U tie: neither
        _sim(5, 2.0, 2.0, 2.0),  # neutral
    ]
    tb = tables(sims)
    fw = tb["frameworks"]
    assert [fw[f]["failures"] for f in ("FI", "AS", "U")] == [1, 1, 1]
    assert tb["paper"]["ties"] == 2 and tb["paper"]["neutral"] == 1
    assert sum(fw[f]["failures"] for f in ("FI", "AS", "U")) + 2 == 6 - 1


def test_r_bits_is_the_mean_of_per_simulation_ratios() -> None:
    """FI's totals differ: the mean of ratios (0.4 + 0.1) / 2, not the ratio of sums 60 / 300."""
    tb = tables([_sim(0, 1.0, 2.0, 4.0, (100, 40)), _sim(1, 1.0, 2.0, 4.0, (200, 20))])
    assert tb["frameworks"]["AS"]["r_bits"] == pytest.approx(0.25)


def test_variants_are_counted_in_their_own_triple() -> None:
    """An AS variant's failures and r_time come from (FI, variant, U), whoever else ran."""
    runs = _sim(0, 1.0, 2.0, 4.0).runs
    runs["AS:x"] = dict(runs["AS"], cost=8.0, paper_bits=10)
    r = SimResult(0, {}, 1.0, runs)
    tb = tables([r], ("FI", "AS", "AS:x", "U"))
    fw = tb["frameworks"]
    assert tb["paper"]["columns"] == ["FI", "AS", "U"]
    assert fw["U"]["failures"] == 1 and fw["AS"]["failures"] == 0  # the paper's table
    assert fw["AS:x"]["failures"] == 1 and fw["AS:x"]["r_time"] == pytest.approx(8.0)
    assert fw["AS:x"]["r_oracle"] == pytest.approx(8.0) and fw["AS:x"]["r_bits"] == 0.1
    alone = tables([SimResult(0, {}, 1.0, {k: runs[k] for k in ("FI", "AS", "U")})])
    assert alone["frameworks"]["AS"] == fw["AS"]


def test_frameworks_are_parsed_and_checked() -> None:
    from tools.experiments.experiment import parse_frameworks
    from world.errors import ScenarioError

    assert parse_frameworks("FI, AS,AS:paper ,U") == ("FI", "AS", "AS:paper", "U")
    for bad in ("FI,AS", "FI,AS:nope,U", "FI,U", "FI,AS,AS,U", "FI,XS,U"):
        with pytest.raises(ScenarioError):
            parse_frameworks(bad)


def test_maze_draw_is_the_first_pair_at_manhattan_distance_ten_and_connected() -> None:
    """The rule, replayed independently on the same random stream: the first drawn pair with
    Manhattan distance >= 10 that is connected through feasible cells."""
    from protocol.grid import cell_cost
    from seeker.planner import plan
    from world.mapsource import build_map

    maze = load_scenario("maze")
    truth = np.asarray(build_map(maze.map))
    free = np.argwhere(truth <= maze.epsilon)
    cost = cell_cost(truth, maze.a, maze.epsilon)
    bound = truth.size * (maze.epsilon + maze.a)
    euclid_short = 0
    for s in range(40):
        v, drawn = variant(maze, 5, s)
        rng = np.random.default_rng([5, s])
        while True:
            a, b = free[rng.integers(0, len(free), size=2)]
            far = abs(a[0] - b[0]) + abs(a[1] - b[1]) >= 10
            if far and plan(cost, tuple(map(int, a)), tuple(map(int, b))).cost < bound:
                break
        assert drawn == {"start": [int(a[0]), int(a[1])], "goal": [int(b[0]), int(b[1])]}
        assert v.seeker_start == tuple(drawn["start"]) and v.goal == tuple(drawn["goal"])
        euclid_short += bool(np.hypot(*(a - b)) < 10)
    assert euclid_short > 0  # the rule is Manhattan, not Euclidean, distance


def test_variants_are_drawn_per_simulation_and_valid() -> None:
    maze = load_scenario("maze")
    a, da = variant(maze, 0, 3)
    b, db = variant(maze, 0, 3)
    c, dc = variant(maze, 0, 4)
    assert da == db and da != dc and a.seeker_start == b.seeker_start
    real = load_scenario("realistic")
    v, d = variant(real, 1, 0)
    assert len(v.supporter_route) == 60 and list(v.supporter_route[0]) == d["supporter_start"]


@pytest.mark.slow
def test_uninformed_runs_once_per_experiment_and_equals_a_fresh_run(monkeypatch) -> None:
    """U never sees the Supporter: one episode serves every route of the realistic experiment."""
    monkeypatch.setattr(experiment, "_uninformed", {})
    real = load_scenario("realistic")
    for s in range(3):
        experiment.simulate(real, 0, s)
    assert len(experiment._uninformed) == 1
    v, _ = variant(real, 0, 2)  # another route: a fresh U episode is the memo, field by field
    fresh, memo = run_episode(v, "u"), next(iter(experiment._uninformed.values()))
    assert (fresh.cost, fresh.steps, fresh.trail) == (memo.cost, memo.steps, memo.trail)


def test_experiment_is_deterministic_and_independent_of_jobs() -> None:
    maze = load_scenario("maze").replace(max_steps=150)
    one = tables(run_experiment(maze, 2, seed=7, jobs=1))
    two = tables(run_experiment(maze, 2, seed=7, jobs=2))
    assert one["rows"] == two["rows"]
    assert np.isfinite(one["frameworks"]["AS"]["r_bits"])


@pytest.mark.slow
def test_sweep_trades_bits_for_time_and_plots(tmp_path) -> None:
    from tools.experiments.plots import plot_experiment, plot_sweep
    from tools.experiments.sweep import run_sweep

    maze = load_scenario("maze").replace(max_steps=80)
    maze = maze.replace(supporter_route=maze.supporter_route[:12])
    sw = run_sweep(maze, [0.0, 0.05], sims=2, seed=1, jobs=1, methods=("paper", "route"))
    assert sw["points"] == sw["methods"]["paper"] and len(sw["methods"]["route"]) == 2
    free, costly = sw["points"]
    assert free["r_bits"] > costly["r_bits"]  # a higher λ₀ sends fewer bits
    assert 0 < costly["r_bits"] < 1 and free["r_oracle"] >= 1 and sw["U"]["r_oracle"] >= 1
    assert plot_sweep(sw, tmp_path, "maze").stat().st_size > 10_000
    tb = tables(run_experiment(maze, 2, seed=1, jobs=1))
    assert all(p.stat().st_size > 10_000 for p in plot_experiment(tb, tmp_path, "maze"))
