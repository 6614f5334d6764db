"""Per-tick cost of running distributed: the same episode in-process and over Zenoh on loopback.

A tick is one lockstep exchange, timed by the world's loop in every case (``Episode.tick_seconds``);
each figure is the best median of ``--repeat`` runs. Three baselines, measured in the same run:

- in-process, shared decoder: the experiment runner; the two agents share one decoder cache, so
  the Seeker's decode of θ* is free (the Supporter already decoded that candidate);
- in-process, one decoder per robot: exactly the computation the three processes do;
- distributed: ``commap demo`` (three processes on loopback, recording on); again with the
  Supporter's speculation off (``--no-speculate``: the same work as in-process, in the same
  order, so the difference is the cost of the messages alone); with a PM QoS CPU latency
  request (``--cpu-latency 0``) when this process may make it (root); and with that request
  and the Supporter pinned to its own core (``taskset``).

The figures are taken in rounds (one run of each per round) so that a slow spell of the machine
hits every way alike. The overhead of distribution is distributed minus the per-robot in-process
baseline; the gap to the shared-decoder runner is printed too. ``docs/performance.md`` explains
the figures.

    python benchmarks/distributed_overhead.py [--scenario realistic] [--mode as] [--repeat 3] [--quick]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from collections.abc import Callable

from tools.demo import run_demo
from tools.experiments.inprocess import run_episode
from tools.runtime.latency import LatencyError, cpu_latency
from world.scenario import load_scenario

# one machine, two cores: the world and the Seeker share CPU 0, the Supporter (the heaviest
# compute) keeps CPU 1 and its caches (`taskset`, util-linux)
PINNED = {
    "world": ("taskset", "-c", "0"),
    "seeker": ("taskset", "-c", "0"),
    "supporter": ("taskset", "-c", "1"),
}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--scenario", default="realistic")
    p.add_argument("--mode", default="as", choices=("as", "fi", "u"))
    p.add_argument("--repeat", type=int, default=3, help="rounds; each figure is the best median")
    p.add_argument(
        "--quick", action="store_true", help="one round, FI, no tuned/pinned variants (tests)"
    )
    args = p.parse_args(argv)
    if args.quick:
        args.repeat, args.mode = 1, "fi"
    scen = load_scenario(args.scenario)
    ref = run_episode(scen, args.mode)
    want = [b.hex() for b in ref.payloads]
    demo_s: list[float] = []

    def distributed(pin: bool = False, speculate: bool = True) -> list[float]:
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as runs:  # the recordings are not this one's point
            code, text, summary = run_demo(
                args.scenario,
                args.mode,
                600,
                prefix=PINNED if pin else None,
                speculate=speculate,
                record_dir=runs,
            )
        demo_s.append(time.perf_counter() - t0)
        if code:
            raise SystemExit(f"demo failed:\n{text}")
        if summary["payloads"] != want:
            raise SystemExit("the distributed run sent other bytes than the in-process one")
        return list(summary["tick_seconds"])

    runs: dict[str, Callable[[], list[float]]] = {
        "shared": lambda: run_episode(scen, args.mode).tick_seconds,
        "own": lambda: run_episode(scen, args.mode, False).tick_seconds,
        "distributed": distributed,
        "no-speculate": lambda: distributed(speculate=False),
    }
    if args.quick:
        del runs["no-speculate"]
    tuned: dict[str, Callable[[], list[float]]] = {} if args.quick else {"tuned": distributed}
    if not args.quick and shutil.which("taskset") and len(os.sched_getaffinity(0)) >= 2:
        tuned["pinned"] = lambda: distributed(pin=True)
    medians: dict[str, list[float]] = {}
    for _ in range(args.repeat):  # rounds, so that a slow spell of the machine hits every way
        for name, run in runs.items():
            medians.setdefault(name, []).append(statistics.median(run()))
        try:
            with cpu_latency(0):
                for name, run in tuned.items():
                    medians.setdefault(name, []).append(statistics.median(run()))
        except LatencyError as exn:
            if not medians.get("tuned"):
                print(f"(no tuned run: {exn})")
            tuned = {}
    best = {name: min(v) for name, v in medians.items()}
    own, shared = best["own"], best["shared"]
    ms = 1e3
    print(f"{args.scenario} / {args.mode}: {ref.steps} ticks, the same bytes every way")
    print(f"  median tick, in-process, shared decoder:     {shared * ms:7.2f} ms")
    print(f"  median tick, in-process, decoder per robot:  {own * ms:7.2f} ms")
    labels = {
        "distributed": "distributed (default)",
        "no-speculate": "distributed, --no-speculate",
        "tuned": "distributed, --cpu-latency 0",
        "pinned": "... and the Supporter alone on CPU 1",
    }
    for name, label in labels.items():
        if name in best:
            print(
                f"  {label + ':':45s}{best[name] * ms:7.2f} ms   added {(best[name] - own) * ms:+.2f} ms"
                f"   (vs shared decoder {(best[name] - shared) * ms:+.2f} ms)"
            )
    print(f"  commap demo wall time, start-up included: best {min(demo_s):.1f} s")


if __name__ == "__main__":
    main()
