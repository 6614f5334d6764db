"""Per-tick cost of running distributed: the same episode in-process and over Zenoh on loopback.

Prints the median tick time of both (the time of one lockstep exchange, measured by the world's
loop in both cases; the best of ``--repeat`` runs of each), the added overhead per tick, and the
wall time of ``commap demo`` (three
process start-up included) on the same scenario.

    python benchmarks/distributed_overhead.py [--scenario maze] [--mode as]
"""

from __future__ import annotations

import argparse
import statistics
import time

from tools.demo import run_demo
from tools.inprocess import run_episode
from world.scenario import load_scenario


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--scenario", default="maze")
    p.add_argument("--mode", default="as", choices=("as", "fi", "u"))
    p.add_argument("--repeat", type=int, default=3, help="runs of each; the best median is kept")
    args = p.parse_args()

    ep = run_episode(load_scenario(args.scenario), args.mode)
    t0 = time.perf_counter()
    code, text, summary = run_demo(args.scenario, args.mode, 600)
    demo_s = time.perf_counter() - t0
    if code:
        raise SystemExit(f"demo failed:\n{text}")
    assert summary["payloads"] == [b.hex() for b in ep.payloads], (
        "distributed run differs from in-process"
    )
    local = statistics.median(ep.tick_seconds)
    remote = statistics.median(summary["tick_seconds"])
    print(f"{args.scenario} / {args.mode}: {ep.steps} ticks, same bytes both ways")
    print(f"  median tick in-process:  {local * 1e3:8.2f} ms")
    print(f"  median tick distributed: {remote * 1e3:8.2f} ms")
    print(
        f"  added per tick:          {(remote - local) * 1e3:8.2f} ms  (ratio {remote / local:.2f})"
    )
    print(f"  commap demo wall time, start-up included: {demo_s:.1f} s")


if __name__ == "__main__":
    main()
