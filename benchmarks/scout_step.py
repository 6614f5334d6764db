"""The Supporter's step under the scout route against the fixed route, in one run (issue 22).

Runs the realistic AS episode (the paper's encoder) with the scenario's fixed route and with the
scout route from the same start for the same T_B,max, alternating ``--rounds`` times, and times
every Supporter step (``SupporterAgent.on_path``: Algorithm 1, and under the scout route also
the choice of its next cell) with its own decoder (no cache shared with the Seeker, as in a
separate process). It also times the scout's choice alone (``Scout.advance``, which the Seeker
runs too): that is what the scout route adds between the Supporter's abstraction and its fly,
so what it costs the world's sense-ahead per tick. Prints medians and the ratio; the issue's
bound is 1.5x.

    python benchmarks/scout_step.py [--rounds 2] [--ticks 60] [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

from tools.experiments.inprocess import InProcessRobots
from world.episode import lockstep, run_config
from world.scenario import load_scenario

ROUTES = ("fixed", "scout")
BOUND = 1.5


def _steps(route: str, ticks: int) -> tuple[list[float], list[float]]:
    """Per Supporter step: the whole step, and the scout's choice of its next cell."""
    scen = load_scenario("realistic")
    scen = scen.replace(max_steps=ticks, supporter_route=scen.supporter_route[:ticks])
    if route == "scout":
        scen = scen.scouting()
    cfg = run_config(scen, "as")
    robots = InProcessRobots(cfg, share_decoder=False)
    sup = robots.supporter
    assert sup is not None
    steps: list[float] = []
    choices: list[float] = []
    on_path = sup.on_path

    def timed(payload: bytes, seeker: int = 0) -> Any:
        t0 = time.perf_counter()
        out = on_path(payload, seeker)
        steps.append(time.perf_counter() - t0)
        return out

    sup.on_path = timed  # type: ignore[method-assign]
    if sup.scout is not None:
        advance = sup.scout.advance

        def timed_advance(*args: Any) -> Any:
            t0 = time.perf_counter()
            out = advance(*args)
            choices.append(time.perf_counter() - t0)
            return out

        sup.scout.advance = timed_advance  # type: ignore[method-assign]
    lockstep(scen, cfg, robots)
    return steps, choices


def run(rounds: int, ticks: int) -> dict[str, Any]:
    """Median Supporter step per route (best of ``rounds`` alternated runs) and their ratio."""
    medians: dict[str, list[float]] = {r: [] for r in ROUTES}
    choice: list[float] = []
    for _ in range(rounds):
        for r in ROUTES:
            steps, choices = _steps(r, ticks)
            medians[r].append(statistics.median(steps))
            if choices:
                choice.append(statistics.median(choices))
    best = {r: min(v) for r, v in medians.items()}
    return {
        "ticks": ticks,
        "rounds": rounds,
        "median_ms": {r: 1e3 * v for r, v in best.items()},
        "choice_ms": 1e3 * min(choice),
        "ratio": best["scout"] / best["fixed"],
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--ticks", type=int, default=60, help="Supporter ticks per episode")
    p.add_argument("--quick", action="store_true", help="one round of 8 ticks (for the tests)")
    args = p.parse_args(argv)
    rounds, ticks = (1, 8) if args.quick else (args.rounds, args.ticks)
    res = run(rounds, ticks)
    ms = res["median_ms"]
    print(
        f"realistic, {ticks} Supporter steps, best of {rounds}: fixed route {ms['fixed']:.2f} ms, "
        f"scout route {ms['scout']:.2f} ms per step: {res['ratio']:.2f}x (bound {BOUND}x); "
        f"the scout's choice alone {res['choice_ms']:.3f} ms per tick"
    )
    return res


if __name__ == "__main__":
    main()
