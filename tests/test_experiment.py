from __future__ import annotations

import numpy as np
import pytest

import tools.experiment as experiment
from tools.experiment import SimResult, run_experiment, tables, variant
from tools.inprocess import run_episode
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
    assert (fw["FI"]["failures"], fw["AS"]["failures"], fw["U"]["failures"]) == (1, 1, 1)
    assert fw["U"]["r_time"] == pytest.approx((4.0 + 1.0 + 1.0) / 3)
    assert fw["AS"]["r_time"] == pytest.approx((2.0 + 1.0 + 2.0) / 3)
    assert fw["AS"]["r_bits"] == pytest.approx((0.4 + 0.4 + 0.6) / 3)
    assert fw["U"]["reached"] == 0 and fw["FI"]["r_oracle"] == pytest.approx(2.0)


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
    from tools.plots import plot_experiment, plot_sweep
    from tools.sweep import run_sweep

    maze = load_scenario("maze").replace(max_steps=80)
    maze = maze.replace(supporter_route=maze.supporter_route[:12])
    sw = run_sweep(maze, [0.0, 0.05], sims=2, seed=1, jobs=1)
    free, costly = sw["points"]
    assert free["r_bits"] > costly["r_bits"]  # a higher λ₀ sends fewer bits
    assert 0 < costly["r_bits"] < 1 and free["r_oracle"] >= 1 and sw["U"]["r_oracle"] >= 1
    assert plot_sweep(sw, tmp_path, "maze").stat().st_size > 10_000
    tb = tables(run_experiment(maze, 2, seed=1, jobs=1))
    assert all(p.stat().st_size > 10_000 for p in plot_experiment(tb, tmp_path, "maze"))
