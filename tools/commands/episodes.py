"""``commap run``, ``experiment`` and ``sweep``: episodes in this process, one or many.

Every output path is checked before the computation starts (a 500-run table is never lost to a
bad ``--json``); the heavy modules (agents, scipy) are imported by the commands, not at the top.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..cliutil import (
    EXIT_NOT_AS_HOPED,
    EXIT_OK,
    EXIT_THROUGH_WALLS,
    MODES_TEXT,
    UsageError,
    add_force_arg,
    add_mode_arg,
    add_scenario_arg,
    check_output,
    check_output_dir,
    command,
    count_int,
    progress,
)
from ..experiments.cluster import add_cluster_arg

if TYPE_CHECKING:
    from world.episode import Episode
    from world.scenario import Scenario

ROWS = ("cost", "steps", "reached", "paper_bits", "payload_bytes")


def episode_dict(ep: Episode) -> dict[str, Any]:
    return {
        "mode": ep.mode,
        "reached": ep.reached,
        "steps": ep.steps,
        "cost": ep.cost,
        "oracle_cost": ep.oracle_cost,
        "paper_bits": ep.paper_bits,
        "payload_bytes": ep.payload_bytes,
        "path_bits": ep.path_bits,
        "path_bytes": ep.path_bytes,
        "messages": ep.messages,
        "thetas": ep.thetas,
        "trail": [list(c) for c in ep.trail],
        **(
            {
                "supporter_trail": [list(c) for c in ep.supporter_trail],
                "flies": ep.flies,
                "fly_bytes": ep.fly_bytes,
            }
            if ep.flies
            else {}
        ),
        **(team_dict(ep) if len(ep.seekers) > 1 or len(ep.links) > 1 else {}),
    }


def team_dict(ep: Episode) -> dict[str, Any]:
    """A team's parts: each Seeker's outcome and trail, each link's bits (``supporter/j->seeker/i``)."""
    return {
        "seekers": [
            {
                "reached": r.reached,
                "steps": r.steps,
                "cost": r.cost,
                "oracle_cost": r.oracle_cost,
                "trail": [list(c) for c in r.trail],
            }
            for r in ep.seekers
        ],
        "links": {
            f"supporter/{j}->seeker/{i}": {
                "paper_bits": v.paper_bits,
                "payload_bytes": v.payload_bytes,
                "messages": v.messages,
                "thetas": v.thetas,
            }
            for (j, i), v in sorted(ep.links.items())
        },
    }


def team_lines(ep: Episode) -> list[str]:
    """Per Seeker and per link, one line each (nothing for a pair)."""
    if len(ep.seekers) < 2 and len(ep.links) < 2:
        return []
    lines = [
        f"seeker/{i}: {'reached its goal' if r.reached else 'stopped'} in {r.steps} steps, "
        f"cost {r.cost:.3f}"
        for i, r in enumerate(ep.seekers)
    ]
    lines += [
        f"supporter/{j} → seeker/{i}: {v.messages} abstractions, {v.paper_bits} paper bits, "
        f"{v.payload_bytes} payload bytes"
        for (j, i), v in sorted(ep.links.items())
    ]
    return lines


def _write_json(path: str, doc: Any, force: bool) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w" if force else "x") as fh:
        json.dump(doc, fh, indent=1)


def cmd_run(args: argparse.Namespace) -> int:
    check_output(args.json, args.force)
    from tools.experiments.inprocess import run_episode
    from world.scenario import load_scenario

    scen = load_scenario(args.scenario)
    scen = with_encoder(scen, args.encoder)
    t0 = time.perf_counter()
    ep = run_episode(scen, args.mode)
    dt = time.perf_counter() - t0
    outcome = ep.outcome + ("" if ep.reached else f" ({scen.max_steps})")
    print(f"scenario {scen.name} mode {args.mode}: {outcome} in {ep.steps} steps ({dt:.2f} s)")
    ratio = (
        f"ratio {ep.cost / ep.oracle_cost:.3f}"
        if ep.reached
        else "ratio - (the run stopped short of the goal: its cost is no path's cost)"
    )
    print(f"  accumulated cost  {ep.cost:.3f}   oracle {ep.oracle_cost:.3f}   {ratio}")
    print(
        f"  supporter → seeker: {ep.messages} messages, {ep.paper_bits} paper bits (Σ n_θ), "
        f"{ep.payload_bytes} payload bytes"
    )
    print(f"  seeker → supporter: {ep.path_bits} path bits, {ep.path_bytes} payload bytes")
    for line in team_lines(ep):
        print(f"  {line}")
    if args.json:
        _write_json(args.json, episode_dict(ep), args.force)
    if ep.reached and ep.infeasible:
        return EXIT_THROUGH_WALLS  # the goal was only reached through walls: not a success
    return EXIT_OK if ep.reached else EXIT_NOT_AS_HOPED


# the rows of the experiment's table and what each one means, printed under it
TABLE_LEGEND = """\
what the rows mean (each over the N simulations, the same ones for every framework):
      failures  simulations where this framework alone had the highest cost of the three (the
                paper's count; a tie for it counts for neither), not runs that missed the goal
   ties, neut.  simulations where two share the highest cost / where all three costs are equal
        r_time  mean of cost / the lowest of the three costs in that simulation (1: the best)
        r_bits  mean of AS's Σ n_θ / FI's Σ n_θ (1: as many bits as FI)
      r_oracle  mean of cost / the optimal path's cost on the true map (>= 1)
       reached  simulations that reached the goal, of N"""


def format_table(tb: dict[str, Any]) -> str:
    """The paper's Table I/II layout (FI, AS, U), plus our extra rows; then, when more than one
    AS variant ran, every variant counted in its own triple (FI, variant, U); then what each
    row means. A cost ratio over a run that did not reach the goal is printed as ``-``."""
    from tools.experiments.experiment import FRAMEWORKS, ratio_or_dash, unfinished

    fw = tb["frameworks"]
    sims = int(tb.get("sims", 0))
    cols = tb.get("paper", {}).get("columns", list(FRAMEWORKS))
    head = f"{'':>14}" + "".join(
        f"{n:>18}" for n in ("Fully-Informed", "Abstraction Sel.", "Uninformed")
    )
    lines = [head]

    def row(label: str, key: str, fmt: str, names: list[str], width: int = 18) -> None:
        cells = []
        for f in names:
            triple = tuple(names) if names is cols else ("FI", f, "U")
            v = ratio_or_dash(fw, key, f, sims, triple)
            if key == "reached" and v is not None:
                cells.append(f"{f'{v}/{sims}':>{width}}")
            else:
                cells.append(f"{'-':>{width}}" if v is None else f"{v:>{width}{fmt}}")
        lines.append(f"{label:>14}" + "".join(cells))

    rows = [
        ("failures", "failures", "d"),
        ("ties", "ties", "d"),
        ("neutral", "neutral", "d"),
        ("r_time", "r_time", ".3f"),
        ("r_bits", "r_bits", ".3f"),
        ("r_oracle", "r_oracle", ".3f"),
        ("reached", "reached", "d"),
        ("mean steps", "mean_steps", ".1f"),
        ("paper bits", "paper_bits", "d"),
        ("payload bytes", "payload_bytes", "d"),
    ]
    for label, key, fmt in rows:
        row(label, key, fmt, cols)
    variants = [f for f in fw if f.startswith("AS") or f.startswith("FI@")]
    if len(variants) > 1:
        lines.append("")
        lines.append("variants, each counted in its own triple (FI, variant, U):")
        lines.append(f"{'':>14}" + "".join(f"{n:>14}" for n in variants))
        for label, key, fmt in rows:
            if key not in ("ties", "neutral"):
                row(label, key, fmt, variants, 14)
    short = {f: unfinished(fw[f], sims) for f in fw if unfinished(fw[f], sims)}
    if short:
        lines.append(
            "-: not computed: "
            + ", ".join(f"{n} of {sims} {f} runs" for f, n in short.items())
            + " did not reach the goal (the step cap), and a cost that stops short of the goal "
            "is no path's cost: no ratio or comparison is made over such a run"
        )
    if "oracle" in tb:
        lines.append(
            f"oracle mean cost {tb['oracle']['mean_cost']:.3f} (the optimal path on the true map: "
            "r_oracle's denominator)"
        )
    lines += ["", TABLE_LEGEND]
    return "\n".join(lines)


def _check_counts(args: argparse.Namespace) -> None:
    if args.sims < 1:
        raise UsageError(f"--sims {args.sims}: give at least 1 simulation")
    if args.jobs < 0:
        raise UsageError(f"--jobs {args.jobs}: give 0 (all cores) or a positive number")


def cmd_experiment(args: argparse.Namespace) -> int:
    _check_counts(args)
    for out in (args.json, args.csv):
        check_output(out, args.force)
    if args.plot:
        check_output_dir(args.plot)
    frameworks = frameworks_arg(args.frameworks)
    from tools.experiments.experiment import default_jobs, run_experiment, tables
    from world.scenario import load_scenario

    scen = load_scenario(args.scenario)
    scen = with_encoder(scen, args.encoder)
    if args.plot:  # the figure's name (tools.experiments.plots) is known once the scenario is
        check_output(Path(args.plot) / f"{scen.name}-experiment.png", args.force)
    jobs = args.jobs or default_jobs()
    t0 = time.perf_counter()
    results = run_experiment(
        scen,
        args.sims,
        seed=args.seed,
        jobs=jobs,
        progress=lambda it, n: progress(it, n, "sim", args.quiet),
        frameworks=frameworks,
        cluster=args.cluster,
    )
    dt = time.perf_counter() - t0
    tb = tables(results, frameworks)
    tb.update(
        {
            "scenario": scen.name,
            "seed": args.seed,
            "seconds": dt,
            "jobs": jobs,
            "method": scen.method,
        }
    )
    where = f"{jobs} jobs"
    if args.cluster:
        tb["cluster"], where = args.cluster, f"cluster {args.cluster}"
    print(
        f"scenario {scen.name}: {args.sims} simulations, seed {args.seed}, {where}, "
        f"{dt:.1f} s ({args.sims / dt:.2f} sims/s); AS = encoder method {scen.method!r}"
    )
    print(format_table(tb))
    if args.json:
        _write_json(args.json, tb, args.force)
    if args.plot:
        from tools.experiments.plots import plot_experiment  # matplotlib only when asked for

        for path in plot_experiment(tb, Path(args.plot), scen.name):
            print(f"figure: {path}")
    if args.csv:
        Path(args.csv).parent.mkdir(parents=True, exist_ok=True)
        with open(args.csv, "w" if args.force else "x", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["sim", "oracle"] + [f"{f}_{k}" for f in frameworks for k in ROWS])
            for r in results:
                w.writerow([r.index, r.oracle] + [r.runs[f][k] for f in frameworks for k in ROWS])
    return EXIT_OK


def _lambdas(text: str) -> list[float]:
    try:
        lambdas = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise UsageError(
            f"--lambdas {text!r} must be comma-separated numbers, e.g. 0,0.002,0.01"
        ) from None
    if not lambdas or min(lambdas) < 0 or any(x != x or x == float("inf") for x in lambdas):
        raise UsageError("give at least one finite λ₀ >= 0 with --lambdas")
    return lambdas


def cmd_sweep(args: argparse.Namespace) -> int:
    _check_counts(args)
    lambdas = _lambdas(args.lambdas)
    check_output(args.json, args.force)
    if args.plot:
        check_output_dir(args.plot)
    from protocol.config import METHODS
    from tools.experiments.experiment import default_jobs
    from tools.experiments.sweep import run_sweep
    from world.scenario import load_scenario

    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    if not methods or any(m not in METHODS for m in methods):
        raise UsageError(f"--methods {args.methods!r}: choose from {', '.join(METHODS)}")
    scen = load_scenario(args.scenario)
    if args.plot:
        check_output(Path(args.plot) / f"{scen.name}-sweep.png", args.force)
    t0 = time.perf_counter()
    if not args.quiet:
        n = args.sims * (len(lambdas) * len(methods) + 1)
        print(
            f"sweep: {n} episodes ({len(lambdas)} λ₀ values x {len(methods)} methods + FI/U, "
            f"{args.sims} each)…",
            file=sys.stderr,
            flush=True,
        )
    sw = run_sweep(
        scen,
        lambdas,
        args.sims,
        seed=args.seed,
        jobs=args.jobs or default_jobs(),
        methods=methods,
        progress=lambda it, n: progress(it, n, "episode", args.quiet),
        cluster=args.cluster,
    )
    print(
        f"scenario {scen.name}: λ₀ sweep over {args.sims} simulations "
        f"({time.perf_counter() - t0:.1f} s)"
    )
    n = sw["sims"]

    def ratio(v: float, reached: int, also: int | None = None) -> str:
        done = reached == n and (also is None or also == n)
        return f"{v:>10.3f}" if done else f"{'-':>10}"

    fi_done = sw["FI"].get("reached", n)
    print(f"{'method':>10}{'lambda0':>10}{'r_bits':>10}{'r_oracle':>10}{'reached':>9}")
    for m, pts in sw["methods"].items():
        for p in pts:
            got = p.get("reached", n)
            print(
                f"{m:>10}{p['lambda0']:>10g}{ratio(p['r_bits'], got, fi_done)}"
                f"{ratio(p['r_oracle'], got)}{f'{got}/{n}':>9}"
            )
    for name, bits in (("FI", 1.0), ("U", 0.0)):
        got = sw[name].get("reached", n)
        print(f"{name:>10}{'':>10}{bits:>10.3f}{ratio(sw[name]['r_oracle'], got)}{f'{got}/{n}':>9}")
    if any(p.get("reached", n) < n for pts in sw["methods"].values() for p in pts) or any(
        sw[f].get("reached", n) < n for f in ("FI", "U")
    ):
        print(
            "-: not computed: some runs did not reach the goal (the step cap), and no ratio is "
            "made over a run that stopped short of it"
        )
    print(
        "r_bits: mean of AS's Σ n_θ / FI's; r_oracle: mean of cost / the optimal path's cost on "
        "the true map (>= 1); reached: simulations that reached the goal, of all"
    )
    if args.json:
        _write_json(args.json, sw, args.force)
    if args.plot:
        from tools.experiments.plots import plot_sweep

        print(f"figure: {plot_sweep(sw, Path(args.plot), scen.name)}")
    return EXIT_OK


def _add_many(p: argparse.ArgumentParser, sims: int) -> None:
    add_scenario_arg(p)
    p.add_argument("--sims", type=int, default=sims, help="number of simulations (random routes)")
    p.add_argument("--jobs", type=int, default=0, help="worker processes (0: all cores)")
    p.add_argument(
        "--seed", type=count_int, default=0, help="simulation s draws from default_rng([seed, s])"
    )


def add_encoder_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--encoder",
        metavar="METHOD",
        help="the Supporter's encoder method, paper, route or guarded (default: the scenario's "
        "[encoder] method, paper unless it names one)",
    )


def with_encoder(scen: Scenario, method: str | None) -> Scenario:
    """``scen`` with the ``--encoder`` method, checked against ``protocol.config.METHODS``."""
    from protocol.config import METHODS

    if method is None:
        return scen
    if method not in METHODS:
        raise UsageError(f"--encoder {method!r}: choose one of {', '.join(METHODS)}")
    return scen.replace(method=method)


def frameworks_arg(spec: str) -> tuple[str, ...]:
    """``--frameworks`` checked (:func:`tools.experiment.parse_frameworks`): a usage error (64)."""
    from tools.experiments.experiment import parse_frameworks
    from world.errors import ScenarioError

    try:
        return parse_frameworks(spec)
    except ScenarioError as exn:
        raise UsageError(str(exn)) from None


FRAMEWORKS_HELP = (
    "comma-separated frameworks run on the same simulations: FI (Fully-Informed), U "
    "(Uninformed) and AS variants (Abstraction Selection; AS = the scenario's encoder method, "
    "AS:<method> another); FI and AS may end in @scout (the Supporter's path chosen online) or "
    "@fixed (the scenario's route), e.g. FI,AS,AS@scout,FI@scout,U"
)


def register(sub: Any) -> None:
    r = command(sub, "run", "one episode in one process (no Zenoh)")
    add_scenario_arg(r)
    add_mode_arg(r)
    r.add_argument("--json", metavar="PATH", help="also write the episode to this JSON file")
    add_encoder_arg(r)
    add_force_arg(r)
    r.set_defaults(func=cmd_run)

    e = command(
        sub,
        "experiment",
        "the paper's experiment: FI, AS and U over many simulations",
        "the paper's experiment: each simulation run under FI, AS and U (Table I)\n\n" + MODES_TEXT,
    )
    _add_many(e, 500)
    e.add_argument("--json", metavar="PATH", help="write the tables to this JSON file")
    e.add_argument("--csv", metavar="PATH", help="write one row per simulation to this CSV file")
    e.add_argument("--plot", metavar="DIR", help="write the figures (r_time, r_bits) to DIR")
    e.add_argument("--frameworks", default="FI,AS,U", help=FRAMEWORKS_HELP)
    add_cluster_arg(e)
    add_encoder_arg(e)
    add_force_arg(e)
    e.set_defaults(func=cmd_experiment)

    s = command(sub, "sweep", "the λ₀ trade-off: AS bits against time, FI and U as references")
    _add_many(s, 50)
    s.add_argument(
        "--lambdas", required=True, help="comma-separated λ₀ values, e.g. 0,0.001,0.004,0.02"
    )
    s.add_argument("--json", metavar="PATH", help="write the points to this JSON file")
    s.add_argument("--plot", metavar="DIR", help="write the trade-off figure to DIR")
    s.add_argument(
        "--methods",
        default="paper,guarded",
        help="encoder methods, one curve each (route also exists)",
    )
    add_cluster_arg(s)
    add_force_arg(s)
    s.set_defaults(func=cmd_sweep)
