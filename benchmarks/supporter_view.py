"""What the Supporter can know of the Seeker's way, per scenario (issue 12: why no encoder that
sees only the Supporter's windows was found to beat both U and the paper's everywhere).

For each simulation of an experiment (the same draws as ``commap experiment``, seed 0), the
Supporter's whole knowledge is every cell its windows cover along its route. The *optimistic
way* is the Seeker's least-cost path with those cells at their true occupancy and every other
cell free: the shortest way consistent with everything the Supporter could ever send. It is
*blocked* when a cell on it is a wall in the true map. Prints, per scenario, in how many
simulations the optimistic way is blocked and the true best way's length against the
optimistic way's (cells entered; mean, lowest, highest).

Where the optimistic way is blocked, nothing the Supporter knows says so: whether the Seeker
should be drawn off it (onto corridors the Supporter saw free, which the paper's cell cost
prices 21× below unknown cells) or left on it depends on the unseen part of the map.

    python benchmarks/supporter_view.py [--scenarios realistic,maze,FILE.toml] [--sims 30] [--quick]
"""

from __future__ import annotations

import tools  # noqa: F401  first: one BLAS thread per process, as in every commap command

# isort: split
import argparse
import statistics

import numpy as np

from protocol.grid import cell_cost
from protocol.window import window_cells
from seeker.planner import plan
from tools.experiments.experiment import variant
from world.errors import ScenarioError
from world.mapsource import build_map
from world.scenario import Scenario, load_scenario

SUITE = "realistic,maze,benchmarks/suite/realistic-s1.toml,benchmarks/suite/maze-loops.toml"


def view(v: Scenario) -> tuple[bool, int, int]:
    """(optimistic way blocked, its length, the true best way's length) for one simulation."""
    truth = np.asarray(build_map(v.map), dtype=np.float64)
    seen = np.zeros(truth.size, dtype=bool)
    for centre in v.supporter_route[: v.t_max]:
        seen[window_cells(centre, v.supporter_window, truth.shape)] = True
    hoped = np.where(seen.reshape(truth.shape), truth, 0.0)
    way = plan(cell_cost(hoped, v.a, v.epsilon), v.seeker_start, v.goal).path[1:]
    best = plan(cell_cost(truth, v.a, v.epsilon), v.seeker_start, v.goal).path[1:]
    blocked = any(truth[r, c] > v.epsilon for r, c in way)
    return blocked, len(way), len(best)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--scenarios", default=SUITE, help="built-in names or scenario files")
    p.add_argument("--sims", type=int, default=30)
    p.add_argument("--quick", action="store_true", help="realistic and maze, 3 simulations")
    args = p.parse_args(argv)
    if args.quick:
        args.scenarios, args.sims = "realistic,maze", 3
    if args.sims < 1:
        raise SystemExit("supporter_view: --sims must be at least 1")
    try:
        scenarios = [load_scenario(source) for source in args.scenarios.split(",")]
    except ScenarioError as exc:
        raise SystemExit(f"supporter_view: {exc}") from None
    print(f"{'scenario':<40} {'sims':>5} {'blocked':>8}   true best / optimistic way (cells)")
    for scen in scenarios:
        rows = [view(variant(scen, 0, s)[0]) for s in range(args.sims)]
        ratios = [best / max(way, 1) for _, way, best in rows]
        blocked = sum(b for b, _, _ in rows)
        print(
            f"{scen.name:<40} {args.sims:>5} {blocked:>8}   {statistics.mean(ratios):.2f} "
            f"(lowest {min(ratios):.2f}, highest {max(ratios):.2f})"
        )


if __name__ == "__main__":
    main()
