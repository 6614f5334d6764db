"""``commap suite`` and ``commap seeds``: the map suite, and the realistic map-seed scan.

Both run many in-process episodes; like ``experiment``, they import the agents only when run.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from ..cliutil import EXIT_OK, UsageError, add_force_arg, check_output, command, count_int
from .episodes import FRAMEWORKS_HELP, _check_counts, _write_json, frameworks_arg


def cmd_suite(args: argparse.Namespace) -> int:
    _check_counts(args)
    check_output(args.json, args.force)
    frameworks = frameworks_arg(args.frameworks) if args.frameworks else None
    from tools.experiments.experiment import default_jobs
    from tools.experiments.suite import (
        FRAMEWORKS,
        format_suite,
        markdown_suite,
        run_suite,
        suite_scenarios,
    )

    frameworks = frameworks or FRAMEWORKS
    sources = args.scenarios or suite_scenarios()
    sims, steps, route = (2, 60, 12) if args.quick else (args.sims, None, None)
    if args.quick and not args.scenarios:
        sources = sources[:2]
    t0 = time.perf_counter()
    rows = run_suite(
        sources, sims, args.seed, args.jobs or default_jobs(), steps, route, frameworks
    )
    print(
        f"suite: {len(rows)} scenarios, {sims} simulations each, {time.perf_counter() - t0:.1f} s"
    )
    print(format_suite(rows))
    print()
    print(markdown_suite(rows))
    if args.json:
        _write_json(args.json, rows, args.force)
    return EXIT_OK


def _seed_range(text: str) -> list[int]:
    """``N`` or ``FIRST-LAST`` (inclusive, FIRST <= LAST); a usage error otherwise."""
    lo, _, hi = text.partition("-")
    try:
        first, last = int(lo), int(hi or lo)
    except ValueError:
        raise UsageError(f"--seeds {text!r} must be N or FIRST-LAST, e.g. 40-59") from None
    if last < first:
        raise UsageError(f"--seeds {text!r}: FIRST-LAST with FIRST <= LAST, e.g. {last}-{first}")
    return list(range(first, last + 1))


def cmd_seeds(args: argparse.Namespace) -> int:
    _check_counts(args)
    seeds = _seed_range(args.seeds)
    check_output(args.json, args.force)
    frameworks = frameworks_arg(args.frameworks)
    from tools.experiments.experiment import default_jobs, ratio_or_dash, unfinished
    from tools.experiments.seeds import scan, seed_table

    t0 = time.perf_counter()
    out: Any
    if not args.table:
        rows = scan(seeds)
        print(
            "U's cost over the optimal path per realistic map seed, worst first "
            f"({time.perf_counter() - t0:.1f} s)"
        )
        print(f"{'seed':>6}{'U/oracle':>10}  start -> goal")
        for r in rows:
            ratio = f"{r['u_ratio']:>10.3f}" if r.get("reached", True) else f"{'-':>10}"
            print(f"{r['seed']:>6}{ratio}  {r['start']} -> {r['goal']}")
        if not all(r.get("reached", True) for r in rows):
            print("-: U did not reach the goal on that seed (the step cap): no ratio is made")
        print("U/oracle: U's cost over the optimal path's cost on the true map (>= 1)")
        out = rows
    else:
        out = seed_table(seeds, args.sims, frameworks, args.seed, args.jobs or default_jobs())
        print(
            f"{len(seeds)} map seeds x {args.sims} simulations ({time.perf_counter() - t0:.1f} s)"
        )
        w = max(15, max(len(f) for f in frameworks) + 2)  # a column per framework
        print(f"{'':>8}" + "".join(f"{f:>{w}}" for f in frameworks))
        print("r_oracle by map seed:")
        sims = out["sims"]
        for p in out["per_seed"]:
            cells = [
                ratio_or_dash(p["frameworks"], "r_oracle", f, sims, ("FI", f, "U"))
                for f in frameworks
            ]
            print(
                f"{p['seed']:>8}"
                + "".join(f"{'-':>{w}}" if v is None else f"{v:>{w}.3f}" for v in cells)
            )
        print("over the seeds, mean ± standard deviation:")
        for k in ("r_time", "r_oracle", "r_bits"):
            cells = []
            for f in frameworks:
                v = out["summary"][f].get(k)
                short = any(
                    ratio_or_dash(p["frameworks"], k, f, sims, ("FI", f, "U")) is None
                    for p in out["per_seed"]
                    if k in p["frameworks"][f]
                )
                cells.append("-" if v is None or short else f"{v['mean']:.3f} ±{v['std']:.2f}")
            print(f"{k:>8}" + "".join(f"{c:>{w}}" for c in cells))
        cells = []
        for f in frameworks:
            v = out["summary"][f].get("vs_U")
            cells.append("-" if v is None or f == "U" else f"{v['mean']:+.3f} ±{v['se']:.3f}")
        print(f"{'vs U':>8}" + "".join(f"{c:>{w}}" for c in cells) + "  (paired, ± standard error)")
        if any(unfinished(fw, sims) for p in out["per_seed"] for fw in p["frameworks"].values()):
            print(
                "-: not computed: some runs did not reach the goal (the step cap), and no ratio "
                "is made over a run that stopped short of it"
            )
        print(
            "r_time: cost / the lowest cost of the three; r_oracle: cost / the optimal path's "
            "cost on the true map; r_bits: Σ n_θ / FI's; each a mean over the seed's simulations"
        )
    if args.json:
        _write_json(args.json, out, args.force)
    return EXIT_OK


def _sizes(text: str) -> tuple[tuple[int, int], ...]:
    """``--sizes 1x1,2x1``: (K Supporters, M Seekers) pairs, each 1 to 16."""
    out = []
    for part in text.split(","):
        k, _, m = part.strip().partition("x")
        if not (k.isdigit() and m.isdigit() and 1 <= int(k) <= 16 and 1 <= int(m) <= 16):
            raise UsageError(f"--sizes {text!r}: give KxM pairs, e.g. 1x1,2x1,3x1 (1 to 16 each)")
        out.append((int(k), int(m)))
    return tuple(out)


def cmd_teams(args: argparse.Namespace) -> int:
    _check_counts(args)
    check_output(args.json, args.force)
    from tools.experiments.experiment import default_jobs
    from tools.experiments.teams import SIZES, markdown_team_table, team_table
    from world.scenario import load_scenario

    chosen = _sizes(args.sizes) if args.sizes else SIZES
    t0 = time.perf_counter()
    out = {}
    for source in args.scenarios:
        base = load_scenario(source)
        if args.quick:  # short episodes: a check that the table is made, not a result
            base = base.replace(max_steps=40, supporter_route=base.supporter_route[:10])
        sims = 2 if args.quick else args.sims
        sizes = SIZES[:2] + SIZES[3:4] if args.quick else chosen

        def done(row: dict[str, Any]) -> None:  # a long table: each row as it is made
            print(
                f"  K={row['K']} M={row['M']} done ({time.perf_counter() - t0:.0f} s)", flush=True
            )

        rows = team_table(base, sims, args.seed, args.jobs or default_jobs(), sizes, done)
        print(f"{base.name}: {sims} simulations per team size ({time.perf_counter() - t0:.1f} s)")
        print(markdown_team_table(rows, base.name))
        out[base.name] = rows
    if args.json:
        _write_json(args.json, out, args.force)
    return EXIT_OK


def register(sub: Any) -> None:
    te = command(
        sub, "teams", "what a team buys: FI, AS, U over K = 1, 2, 3 Supporters and M = 1, 2 Seekers"
    )
    te.add_argument(
        "scenarios", nargs="*", default=["realistic", "maze"], help="scenarios (default: both)"
    )
    te.add_argument("--sims", type=int, default=20, help="simulations per team size")
    te.add_argument(
        "--sizes", help="team sizes KxM, comma-separated (default 1x1,2x1,3x1,1x2,2x2,3x2)"
    )
    te.add_argument("--jobs", type=int, default=0, help="worker processes (0: all cores)")
    te.add_argument("--seed", type=int, default=0, help="the experiment seed")
    te.add_argument("--json", metavar="PATH", help="write the rows to this JSON file")
    te.add_argument("--quick", action="store_true", help="2 short simulations, 3 team sizes")
    add_force_arg(te)
    te.set_defaults(func=cmd_teams)

    su = command(
        sub, "suite", "the map suite: FI, the paper's and the guarded AS encoder and U, one table"
    )
    su.add_argument("scenarios", nargs="*", help="scenarios (default: the whole suite)")
    su.add_argument("--sims", type=int, default=100, help="simulations per scenario")
    su.add_argument("--jobs", type=int, default=0, help="worker processes (0: all cores)")
    su.add_argument("--seed", type=count_int, default=0, help="the experiment seed")
    su.add_argument("--json", metavar="PATH", help="write the rows to this JSON file")
    su.add_argument(
        "--frameworks",
        help="the frameworks run on every scenario (default: FI,AS:paper,AS:guarded,U; "
        "e.g. FI,AS:paper,AS:route,AS:guarded,U)",
    )
    su.add_argument(
        "--quick", action="store_true", help="2 short simulations of the first two scenarios"
    )
    add_force_arg(su)
    su.set_defaults(func=cmd_suite)

    se = command(
        sub, "seeds", "realistic map seeds: the scan that picked seed 52, or --table over seeds"
    )
    se.add_argument("--seeds", default="0-59", help="N or FIRST-LAST (inclusive)")
    se.add_argument("--table", action="store_true", help="run the experiment on every seed")
    se.add_argument("--sims", type=int, default=50, help="simulations per seed (--table)")
    se.add_argument("--frameworks", default="FI,AS,U", help=FRAMEWORKS_HELP)
    se.add_argument("--jobs", type=int, default=0, help="worker processes (0: all cores)")
    se.add_argument("--seed", type=count_int, default=0, help="the experiment seed")
    se.add_argument("--json", metavar="PATH", help="write the results to this JSON file")
    add_force_arg(se)
    se.set_defaults(func=cmd_seeds)
