"""Per-tick cost of running distributed: the same episode in-process and over Zenoh on loopback.

A tick is one lockstep exchange, timed by the world's loop in every case (``Episode.tick_seconds``);
each figure is the best median of ``--repeat`` runs. Three baselines, measured in the same run:

- in-process, shared decoder: the experiment runner; the two agents share one decoder cache, so
  the Seeker's decode of θ* is free (the Supporter already decoded that candidate);
- in-process, one decoder per robot: exactly the computation the three processes do;
- distributed: ``commap demo`` (three processes on loopback, recording on), and again with a
  PM QoS CPU latency request (``--cpu-latency 0``) when this process may make it (root), and
  with that request and the Supporter pinned to its own core (``taskset``).

The overhead of distribution is distributed minus the per-robot in-process baseline; the gap to
the shared-decoder runner is printed too. ``docs/performance.md`` explains the figures.

    python benchmarks/distributed_overhead.py [--scenario realistic] [--mode as] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import time
from collections.abc import Callable

from tools.demo import run_demo
from tools.inprocess import run_episode
from tools.latency import LatencyError, cpu_latency
from world.scenario import load_scenario

# one machine, two cores: the world and the Seeker share CPU 0, the Supporter (the heaviest
# compute) keeps CPU 1 and its caches (`taskset`, util-linux)
PINNED = {
    "world": ("taskset", "-c", "0"),
    "seeker": ("taskset", "-c", "0"),
    "supporter": ("taskset", "-c", "1"),
}


def best_median(repeat: int, run: Callable[[], list[float]]) -> float:
    return min(statistics.median(run()) for _ in range(repeat))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--scenario", default="realistic")
    p.add_argument("--mode", default="as", choices=("as", "fi", "u"))
    p.add_argument("--repeat", type=int, default=3, help="runs of each; the best median is kept")
    args = p.parse_args()
    scen = load_scenario(args.scenario)
    ref = run_episode(scen, args.mode)
    want = [b.hex() for b in ref.payloads]
    demo_s: list[float] = []

    def distributed(pin: bool = False) -> list[float]:
        t0 = time.perf_counter()
        code, text, summary = run_demo(
            args.scenario, args.mode, 600, prefix=PINNED if pin else None
        )
        demo_s.append(time.perf_counter() - t0)
        if code:
            raise SystemExit(f"demo failed:\n{text}")
        if summary["payloads"] != want:
            raise SystemExit("the distributed run sent other bytes than the in-process one")
        return list(summary["tick_seconds"])

    shared = best_median(args.repeat, lambda: run_episode(scen, args.mode).tick_seconds)
    own = best_median(args.repeat, lambda: run_episode(scen, args.mode, False).tick_seconds)
    remote = best_median(args.repeat, distributed)
    tuned: float | None = None
    pinned: float | None = None
    try:
        with cpu_latency(0):
            tuned = best_median(args.repeat, distributed)
            if shutil.which("taskset") and len(os.sched_getaffinity(0)) >= 2:
                pinned = best_median(args.repeat, lambda: distributed(pin=True))
    except LatencyError as exn:
        print(f"(no tuned run: {exn})")
    ms = 1e3
    print(f"{args.scenario} / {args.mode}: {ref.steps} ticks, the same bytes every way")
    print(f"  median tick, in-process, shared decoder:   {shared * ms:8.2f} ms")
    print(f"  median tick, in-process, decoder per robot: {own * ms:7.2f} ms")
    print(f"  median tick, distributed:                   {remote * ms:7.2f} ms")
    print(
        f"  added by distribution (vs decoder per robot): {(remote - own) * ms:+.2f} ms"
        f"   (vs shared decoder: {(remote - shared) * ms:+.2f} ms)"
    )
    if tuned is not None:
        print(f"  median tick, distributed, --cpu-latency 0:   {tuned * ms:7.2f} ms")
        print(
            f"  added by distribution, --cpu-latency 0:      {(tuned - own) * ms:+.2f} ms"
            f"   (vs shared decoder: {(tuned - shared) * ms:+.2f} ms)"
        )
    if pinned is not None:
        print(f"  ... and the Supporter alone on CPU 1:          {pinned * ms:7.2f} ms")
        print(
            f"  added by distribution, tuned and pinned:      {(pinned - own) * ms:+.2f} ms"
            f"   (vs shared decoder: {(pinned - shared) * ms:+.2f} ms)"
        )
    print(f"  commap demo wall time, start-up included: best {min(demo_s):.1f} s")


if __name__ == "__main__":
    main()
