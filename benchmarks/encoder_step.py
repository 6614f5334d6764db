"""Encoder step time: the project's decoder path against the naive reference, in one run.

For one realistic AS episode, every ``--every``-th Supporter tick runs Algorithm 1 twice on the
same inputs: with the naive decoder (one Clarabel QP over every unknown cell, per candidate) and
with the project's decoder (components, closed forms, class merging, cache), and checks both
choose the same θ. Prints the median step time of each, their ratio, and the experiment's
throughput (simulations per second, FI + AS + U per simulation) measured in the same run.

    python benchmarks/encoder_step.py [--every 6] [--sims 6] [--jobs 2]
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import supporter.agent as agent_mod
from protocol.decoder import Estimate, Partial, decode_reference
from protocol.knowledge import Knowledge, Rows
from supporter.encoder import choose
from tools.experiment import run_experiment
from tools.inprocess import run_episode
from world.scenario import load_scenario


class NaiveDecoder:
    """The reference: the whole problem as one QP per candidate, no reuse, no distortion bound
    (the encoder's interface: ``base(k).with_rows(extra)``, then ``complete``)."""

    def decode(self, k: Knowledge, extra: Rows | None = None) -> Estimate:
        return Estimate(decode_reference(k, extra), 1, 0, 0, 0.0)

    def base(self, k: Knowledge) -> NaiveDecoder._Base:
        return NaiveDecoder._Base(k)

    def complete(self, part: Partial) -> Estimate:
        return Estimate(part.x, 1, 0, 0, 0.0)

    class _Base:
        def __init__(self, k: Knowledge) -> None:
            self.k = k

        def with_rows(self, extra: Rows) -> Partial:
            return Partial(decode_reference(self.k, extra), [], 0, 0, 0.0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--every", type=int, default=6, help="measure the naive encoder every N ticks")
    p.add_argument("--sims", type=int, default=6, help="simulations for the throughput figure")
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()

    scen = load_scenario("realistic")
    fast: list[float] = []
    naive: list[float] = []
    agree = 0
    tick = [0]

    def timed_choose(*a: Any, **kw: Any):  # same signature as supporter.encoder.choose
        t0 = time.perf_counter()
        got = choose(*a, **kw)
        fast_t = time.perf_counter() - t0
        if tick[0] % args.every == 0:
            fast.append(fast_t)
            cb, center, mirror, _dec, sensed, w, lam = a
            t0 = time.perf_counter()
            ref = choose(cb, center, mirror, NaiveDecoder(), sensed, w, lam)
            naive.append(time.perf_counter() - t0)
            nonlocal_agree(ref.theta == got.theta)
        tick[0] += 1
        return got

    def nonlocal_agree(same: bool) -> None:
        nonlocal agree
        agree += same

    agent_mod.choose = timed_choose  # type: ignore[assignment]
    t0 = time.perf_counter()
    ep = run_episode(scen, "as")
    episode_s = time.perf_counter() - t0
    agent_mod.choose = choose  # type: ignore[assignment]

    mf, mn = statistics.median(fast), statistics.median(naive)
    print(
        f"realistic AS episode: {ep.steps} steps, {ep.messages} abstractions ({episode_s:.1f} s incl. naive runs)"
    )
    print(f"encoder step, median over {len(fast)} ticks:")
    print(f"  naive reference (one QP over all unknown cells per candidate): {mn * 1e3:9.1f} ms")
    print(f"  project decoder path:                                          {mf * 1e3:9.1f} ms")
    print(f"  speed-up: {mn / mf:.1f}x   same θ chosen on {agree}/{len(fast)} ticks")

    t0 = time.perf_counter()
    run_experiment(scen, args.sims, seed=0, jobs=args.jobs)
    dt = time.perf_counter() - t0
    print(
        f"experiment throughput: {args.sims} simulations in {dt:.1f} s with {args.jobs} jobs = "
        f"{args.sims / dt:.2f} sims/s -> 500 runs in about {500 / (args.sims / dt) / 60:.1f} min"
    )


if __name__ == "__main__":
    main()
