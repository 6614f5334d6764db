"""Encoder step time: the project's decoder path against the naive reference, in one run.

For one realistic AS episode, every ``--every``-th Supporter tick runs Algorithm 1 twice on the
same inputs: with the naive decoder (one Clarabel QP over every unknown cell, per candidate) and
with the project's decoder (components, closed forms, class merging, cache), and checks both
choose the same θ. Prints the median step time of each, their ratio, and the experiment's
throughput (simulations per second, FI + AS + U per simulation) measured in the same run.

    python benchmarks/encoder_step.py [--every 6] [--sims 6] [--jobs 2] [--quick]

It patches ``supporter.agent.candidates`` and ``choose_from`` (what ``on_path`` calls): the
project's step is both calls; the naive one reruns the choice on the same candidates with every
decode replaced by ``decode_reference``. Exits non-zero if a θ differs.
"""

from __future__ import annotations

import tools  # noqa: F401  first: one BLAS thread per process, as in every commap command

# isort: split
import argparse
import dataclasses
import statistics
import time
from typing import Any

import numpy as np

import supporter.agent as agent_mod
from protocol.decoder import Estimate, Partial, WarmState, decode_reference
from protocol.knowledge import Knowledge, Rows
from supporter.encoder import Candidates, Choice, candidates, choose_from
from tools.experiments.experiment import run_experiment
from tools.experiments.inprocess import run_episode
from world.scenario import load_scenario


class NaiveDecoder:
    """The reference: the whole problem as one QP per candidate, no reuse, no distortion bound
    (the encoder's interface: ``base(k).with_rows(extra)``, then ``complete``)."""

    def decode(self, k: Knowledge, extra: Rows | None = None) -> Estimate:
        return Estimate(decode_reference(k, extra), 1, 0, 0, 0.0)

    def checkpoint(self) -> WarmState:  # no warm starts to keep: Clarabel starts cold
        return np.zeros(0, np.int8), np.zeros(0, np.int8)

    def rollback(self, state: WarmState) -> None:
        pass

    def base(self, k: Knowledge) -> NaiveDecoder._Base:
        return NaiveDecoder._Base(k)

    def complete(self, part: Partial) -> Estimate:
        return Estimate(part.x, 1, 0, 0, 0.0)

    class _Base:
        def __init__(self, k: Knowledge) -> None:
            self.k = k

        def with_rows(self, extra: Rows) -> Partial:
            return Partial(decode_reference(self.k, extra), [], 0, 0, 0.0)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--scenario", default="realistic")
    p.add_argument("--max-ticks", type=int, default=0, help="measure at most N ticks (0: all)")
    p.add_argument("--every", type=int, default=6, help="measure the naive encoder every N ticks")
    p.add_argument("--sims", type=int, default=6, help="simulations for the throughput figure")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--quick", action="store_true", help="2 measured ticks, 1 simulation (tests)")
    args = p.parse_args(argv)
    if args.quick:
        args.every, args.max_ticks, args.sims, args.jobs = max(args.every, 10), 2, 1, 1

    scen = load_scenario(args.scenario)
    fast: list[float] = []
    naive: list[float] = []
    fast_cpu: list[float] = []  # CPU time too: steadier than the wall clock on a shared machine
    naive_cpu: list[float] = []
    agree = 0
    tick = 0
    pending_candidates = [0.0, 0.0]  # wall and CPU time of the last candidates() call

    def timed_candidates(*a: Any, **kw: Any) -> Candidates:
        t0, c0 = time.perf_counter(), time.process_time()
        got = candidates(*a, **kw)
        pending_candidates[:] = [time.perf_counter() - t0, time.process_time() - c0]
        return got

    def timed_choose_from(
        ready: Candidates,
        decoder: Any,
        sensed: Any,
        weights: Any,
        lambda0: float,
        cells: Any = None,
    ) -> Choice:
        nonlocal agree, tick
        t0, c0 = time.perf_counter(), time.process_time()
        got = choose_from(ready, decoder, sensed, weights, lambda0, cells)
        fast_t = time.perf_counter() - t0 + pending_candidates[0]
        fast_c = time.process_time() - c0 + pending_candidates[1]
        room = not args.max_ticks or len(fast) < args.max_ticks
        if tick % args.every == 0 and ready.base is not None and room:
            fast.append(fast_t)
            fast_cpu.append(fast_c)
            t0, c0 = time.perf_counter(), time.process_time()
            ref_ready = dataclasses.replace(ready, base=NaiveDecoder._Base(ready.mirror))
            ref = choose_from(ref_ready, NaiveDecoder(), sensed, weights, lambda0, cells)  # type: ignore[arg-type]
            naive.append(time.perf_counter() - t0)
            naive_cpu.append(time.process_time() - c0)
            agree += ref.theta == got.theta
        tick += 1
        return got

    # the Supporter calls these two per tick (on_path); the patch times them in place
    agent_mod.candidates = timed_candidates  # type: ignore[assignment]
    agent_mod.choose_from = timed_choose_from  # type: ignore[assignment]
    try:
        t0 = time.perf_counter()
        ep = run_episode(scen, "as")
        episode_s = time.perf_counter() - t0
    finally:
        agent_mod.candidates = candidates  # type: ignore[assignment]
        agent_mod.choose_from = choose_from  # type: ignore[assignment]
    if not fast:
        raise SystemExit("encoder_step: no encoder step was measured (the Supporter never chose)")

    mf, mn = statistics.median(fast), statistics.median(naive)
    print(
        f"{args.scenario} AS episode: {ep.steps} steps, {ep.messages} abstractions "
        f"({episode_s:.1f} s incl. naive runs)"
    )
    print(f"encoder step (candidates + choice), median over {len(fast)} ticks:")
    print(f"  naive reference (one QP over all unknown cells per candidate): {mn * 1e3:9.1f} ms")
    print(f"  project decoder path:                                          {mf * 1e3:9.1f} ms")
    print(f"  speed-up: {mn / mf:.1f}x   same θ chosen on {agree}/{len(fast)} ticks")
    cf, cn = statistics.median(fast_cpu), statistics.median(naive_cpu)
    print(f"  CPU time, median: naive {cn * 1e3:.1f} ms, project {cf * 1e3:.1f} ms: {cn / cf:.1f}x")
    if agree != len(fast):
        raise SystemExit(f"encoder_step: θ differs from the reference on {len(fast) - agree} ticks")

    t0 = time.perf_counter()
    run_experiment(scen, args.sims, seed=0, jobs=args.jobs)
    dt = time.perf_counter() - t0
    print(
        f"experiment throughput: {args.sims} simulations in {dt:.1f} s with {args.jobs} jobs = "
        f"{args.sims / dt:.2f} sims/s -> 500 runs in about {500 / (args.sims / dt) / 60:.1f} min"
    )


if __name__ == "__main__":
    main()
