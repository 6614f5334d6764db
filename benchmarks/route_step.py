"""Encoder step time: the route-aware and guarded encoders against the paper's, in one run.

Runs the realistic AS episode once per encoder method, alternating the methods ``--rounds``
times, and times every Supporter step (``SupporterAgent.on_path``: lines 1–11 of Algorithm 1, or
the route-aware choice) with its own decoder (no cache shared with the Seeker, as in a separate
process). Prints the median step of each method and its ratio to the paper's; the issue's bound is 3×.

    python benchmarks/route_step.py [--rounds 2] [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

from tools.experiments.inprocess import InProcessRobots
from world.episode import lockstep, run_config
from world.scenario import load_scenario

METHODS = ("paper", "route", "guarded")
BOUND = 3.0


def _steps(method: str, ticks: int) -> list[float]:
    scen = load_scenario("realistic").replace(method=method)
    scen = scen.replace(max_steps=ticks, supporter_route=scen.supporter_route[:ticks])
    cfg = run_config(scen, "as")
    robots = InProcessRobots(cfg, share_decoder=False)
    sup = robots.supporter
    assert sup is not None
    times: list[float] = []
    original = sup.on_path

    def timed(payload: bytes, seeker: int = 0) -> Any:
        t0 = time.perf_counter()
        out = original(payload, seeker)
        times.append(time.perf_counter() - t0)
        return out

    sup.on_path = timed  # type: ignore[method-assign]
    lockstep(scen, cfg, robots)
    return times


def run(rounds: int, ticks: int) -> dict[str, Any]:
    """Median Supporter step per method (best of ``rounds`` alternated runs) and the ratio."""
    medians: dict[str, list[float]] = {m: [] for m in METHODS}
    for _ in range(rounds):
        for m in METHODS:
            medians[m].append(statistics.median(_steps(m, ticks)))
    best = {m: min(v) for m, v in medians.items()}
    return {
        "ticks": ticks,
        "rounds": rounds,
        "median_ms": {m: 1e3 * v for m, v in best.items()},
        "ratio": best["route"] / best["paper"],
        "ratios": {m: best[m] / best["paper"] for m in METHODS},
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--ticks", type=int, default=60, help="Supporter ticks per episode")
    p.add_argument("--quick", action="store_true", help="one round of 8 ticks (for the tests)")
    args = p.parse_args(argv)
    rounds, ticks = (1, 8) if args.quick else (args.rounds, args.ticks)
    res = run(rounds, ticks)
    ms, ratios = res["median_ms"], res["ratios"]
    print(
        f"realistic, {ticks} Supporter steps, best of {rounds}: paper {ms['paper']:.1f} ms, "
        f"route {ms['route']:.1f} ms per step: {res['ratio']:.2f}x (bound {BOUND:.0f}x); "
        f"guarded {ms['guarded']:.1f} ms per step: {ratios['guarded']:.2f}x"
    )
    return res


if __name__ == "__main__":
    main()
