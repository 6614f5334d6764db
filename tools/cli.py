"""The ``commap`` command line. Only this module prints; everything it calls returns data."""

from __future__ import annotations

import argparse
import csv
import functools
import json
import logging
import signal
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from protocol.config import RunConfig
from protocol.errors import ProtocolError
from protocol.keys import RunIdError, check_run_id
from tools.inprocess import run_episode
from world.episode import Episode
from world.errors import PeerLost, WorldError
from world.node import WorldResult, serve_world
from world.scenario import load_scenario

from .demo import cmd_demo
from .experiment import FRAMEWORKS, SimResult, default_jobs, run_experiment, tables
from .recording_cli import register_recording_commands
from .runtime.credentials_cli import register_credentials_command
from .runtime.latency import LatencyError, add_latency_arg, cpu_latency
from .runtime.net import (
    NetError,
    add_network_args,
    open_router,
    open_to_its_network,
    zenoh_config,
)
from .runtime.robot import Node, run_robot
from .summary import summary_lines

log = logging.getLogger("commap")


def _episode_dict(ep: Episode) -> dict[str, Any]:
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
    }


def cmd_run(args: argparse.Namespace) -> int:
    scen = load_scenario(args.scenario)
    t0 = time.perf_counter()
    ep = run_episode(scen, args.mode)
    dt = time.perf_counter() - t0
    outcome = "reached the goal" if ep.reached else f"stopped at the step cap ({scen.max_steps})"
    print(f"scenario {scen.name} mode {args.mode}: {outcome} in {ep.steps} steps ({dt:.2f} s)")
    print(
        f"  accumulated cost  {ep.cost:.3f}   oracle {ep.oracle_cost:.3f}   ratio {ep.cost / ep.oracle_cost:.3f}"
    )
    print(
        f"  supporter → seeker: {ep.messages} messages, {ep.paper_bits} paper bits (Σ n_θ), "
        f"{ep.payload_bytes} payload bytes"
    )
    print(f"  seeker → supporter: {ep.path_bits} path bits, {ep.path_bytes} payload bytes")
    if args.json:
        Path(args.json).write_text(json.dumps(_episode_dict(ep), indent=1))
    return 0 if ep.reached else 3


def _progress(it: Iterator[SimResult], total: int) -> Iterator[SimResult]:
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return it
    return iter(tqdm(it, total=total, unit="sim", file=sys.stderr, disable=not sys.stderr.isatty()))


def format_table(tb: dict[str, Any]) -> str:
    """The paper's Table I/II layout, plus our extra rows."""
    fw = tb["frameworks"]
    head = f"{'':>14}" + "".join(
        f"{n:>18}" for n in ("Fully-Informed", "Abstraction Sel.", "Uninformed")
    )
    lines = [head]

    def row(label: str, key: str, fmt: str) -> None:
        cells = []
        for f in FRAMEWORKS:
            v = fw[f].get(key)
            cells.append(f"{'-':>18}" if v is None else f"{v:>18{fmt}}")
        lines.append(f"{label:>14}" + "".join(cells))

    row("failures", "failures", "d")
    row("neutral", "neutral", "d")
    row("r_time", "r_time", ".3f")
    row("r_bits", "r_bits", ".3f")
    row("r_oracle", "r_oracle", ".3f")
    row("reached", "reached", "d")
    row("mean steps", "mean_steps", ".1f")
    row("paper bits", "paper_bits", "d")
    row("payload bytes", "payload_bytes", "d")
    return "\n".join(lines)


def cmd_experiment(args: argparse.Namespace) -> int:
    scen = load_scenario(args.scenario)
    jobs = args.jobs or default_jobs()
    t0 = time.perf_counter()
    results = run_experiment(scen, args.sims, seed=args.seed, jobs=jobs, progress=_progress)
    dt = time.perf_counter() - t0
    tb = tables(results)
    tb.update({"scenario": scen.name, "seed": args.seed, "seconds": dt, "jobs": jobs})
    print(
        f"scenario {scen.name}: {args.sims} simulations, seed {args.seed}, {jobs} jobs, "
        f"{dt:.1f} s ({args.sims / dt:.2f} sims/s)"
    )
    print(format_table(tb))
    print(f"oracle mean cost {tb['oracle']['mean_cost']:.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps(tb, indent=1))
    if args.plot:
        from .plots import plot_experiment  # matplotlib only when asked for

        for path in plot_experiment(tb, Path(args.plot), scen.name):
            print(f"figure: {path}")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(
                ["sim", "oracle"]
                + [
                    f"{f}_{k}"
                    for f in FRAMEWORKS
                    for k in ("cost", "steps", "reached", "paper_bits", "payload_bytes")
                ]
            )
            for r in results:
                w.writerow(
                    [r.index, r.oracle]
                    + [
                        r.runs[f][k]
                        for f in FRAMEWORKS
                        for k in ("cost", "steps", "reached", "paper_bits", "payload_bytes")
                    ]
                )
    return 0


def _on_sigterm(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def format_summary(res: WorldResult) -> list[str]:
    ep = res.episode
    outcome = "reached the goal" if ep.reached else "stopped at the step cap"
    lines = summary_lines(
        f"{outcome} in {ep.steps} steps",
        ep.cost,
        ep.messages,
        ep.paper_bits,
        ep.payload_bytes,
        ep.path_bits,
        ep.path_bytes,
        res.fi_bits,
        ep.steps,
        res.reports,
    )
    if res.record:
        lines.append(f"recording: {res.record}")
    return lines


def cmd_world(args: argparse.Namespace) -> int:
    scen = load_scenario(args.scenario)
    run_id = check_run_id(args.run_id or time.strftime("run-%Y%m%d-%H%M%S"))
    record = args.record if args.record is not None else f"runs/{run_id}.mcap"
    conf = zenoh_config(args, router=True)
    warning = open_to_its_network(args)

    def open_session() -> Any:
        session = open_router(conf, args.listen, args.connect)
        if warning:  # once it listens: a world that cannot listen has one line to say
            print(warning, file=sys.stderr, flush=True)
        return session

    signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        res = serve_world(
            scen,
            args.mode,
            open_session,
            run_id,
            record or None,
            args.pace,
            args.join_timeout,
            args.peer_timeout,
            lambda line: print(f"commap world: {line}", file=sys.stderr, flush=True),
        )
    except PeerLost as exn:
        print(f"commap world: peer lost: {exn}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        where = f"; recording finished at {record}" if record else ""
        print(f"commap world: stopped by a signal{where}", file=sys.stderr)
        return 2
    print(f"run {run_id}: " + "\n  ".join(format_summary(res)), flush=True)
    if args.summary:
        ep = res.episode
        Path(args.summary).write_text(
            json.dumps(
                {
                    "run_id": run_id,
                    "fi_bits": res.fi_bits,
                    "reports": res.reports,
                    "record": res.record,
                    **_episode_dict(ep),
                    "payloads": [p.hex() for p in ep.payloads],
                    "tick_seconds": ep.tick_seconds,
                },
                indent=1,
            )
        )
    return 0


def cmd_robot(args: argparse.Namespace) -> int:
    from seeker.node import SeekerNode
    from supporter.node import SupporterNode

    make: Callable[[RunConfig], Node] = SeekerNode
    if args.command == "supporter":
        make = functools.partial(SupporterNode, speculate=not args.no_speculate)
    run_id = check_run_id(args.run_id) if args.run_id is not None else None
    conf = zenoh_config(args, router=False)
    signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return run_robot(
            args.command, make, conf, args.connect, run_id, args.join_timeout, args.peer_timeout
        )
    except KeyboardInterrupt:
        print(f"commap {args.command}: stopped by a signal", file=sys.stderr)
        return 2


def cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import run_sweep

    scen = load_scenario(args.scenario)
    try:
        lambdas = [float(x) for x in args.lambdas.split(",") if x.strip()]
    except ValueError:
        print(
            f"commap sweep: error: --lambdas {args.lambdas!r} must be comma-separated numbers, e.g. 0,0.002,0.01"
        )
        return 1
    if not lambdas or min(lambdas) < 0:
        print("commap sweep: error: give at least one λ₀ >= 0 with --lambdas")
        return 1
    t0 = time.perf_counter()
    sw = run_sweep(scen, lambdas, args.sims, seed=args.seed, jobs=args.jobs or default_jobs())
    print(
        f"scenario {scen.name}: λ₀ sweep over {args.sims} simulations ({time.perf_counter() - t0:.1f} s)"
    )
    print(f"{'lambda0':>10}{'r_bits':>10}{'r_oracle':>10}")
    for p in sw["points"]:
        print(f"{p['lambda0']:>10g}{p['r_bits']:>10.3f}{p['r_oracle']:>10.3f}")
    print(f"{'FI':>10}{1.0:>10.3f}{sw['FI']['r_oracle']:>10.3f}")
    print(f"{'U':>10}{0.0:>10.3f}{sw['U']['r_oracle']:>10.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps(sw, indent=1))
    if args.plot:
        from .plots import plot_sweep

        print(f"figure: {plot_sweep(sw, Path(args.plot), scen.name)}")
    return 0


def add_speculate_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--no-speculate",
        action="store_true",
        help="the Supporter does no work ahead of the Seeker's path (same bytes, slower ticks)",
    )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="commap", description=__doc__)
    p.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="one episode in one process")
    r.add_argument(
        "--scenario", default="realistic", help="realistic | maze | a scenario TOML file"
    )
    r.add_argument("--mode", choices=("as", "fi", "u"), default="as")
    r.add_argument("--json", help="write the episode to this JSON file")
    r.set_defaults(func=cmd_run)
    e = sub.add_parser(
        "experiment", help="the paper's experiment: FI, AS and U over many simulations"
    )
    e.add_argument("--scenario", default="realistic")
    e.add_argument("--sims", type=int, default=500)
    e.add_argument("--jobs", type=int, default=0, help="worker processes (default: all cores)")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--json")
    e.add_argument("--csv")
    e.add_argument(
        "--plot", metavar="DIR", help="write the figures (r_time and r_bits spread) to DIR"
    )
    e.set_defaults(func=cmd_experiment)
    sw = sub.add_parser(
        "sweep", help="the λ₀ trade-off: AS bits against time, FI and U as references"
    )
    sw.add_argument("--scenario", default="realistic")
    sw.add_argument(
        "--lambdas", required=True, help="comma-separated λ₀ values, e.g. 0,0.001,0.004,0.02"
    )
    sw.add_argument("--sims", type=int, default=50)
    sw.add_argument("--jobs", type=int, default=0)
    sw.add_argument("--seed", type=int, default=0)
    sw.add_argument("--json")
    sw.add_argument("--plot", metavar="DIR")
    sw.set_defaults(func=cmd_sweep)

    w = sub.add_parser("world", help="the world: truth, clock, sensing, Zenoh router and recorder")
    w.add_argument("--scenario", default="realistic")
    w.add_argument("--mode", choices=("as", "fi", "u"), default="as")
    w.add_argument("--record", help="MCAP file (default runs/<run-id>.mcap; '' to disable)")
    w.add_argument(
        "--pace", type=float, default=0.0, help="minimum seconds per tick (for people watching)"
    )
    w.add_argument("--summary", help="write the run's summary to this JSON file")
    add_network_args(w, router=True)
    add_latency_arg(w)
    w.set_defaults(func=cmd_world)
    for role in ("seeker", "supporter"):
        r = sub.add_parser(role, help=f"the {role} robot (needs only the world's endpoint)")
        if role == "supporter":
            add_speculate_arg(r)
        add_network_args(r, router=False)
        add_latency_arg(r)
        r.set_defaults(func=cmd_robot)
    d = sub.add_parser(
        "demo", help="world, seeker and supporter as three processes on this machine"
    )
    d.add_argument("--scenario", default="realistic")
    d.add_argument("--mode", choices=("as", "fi", "u"), default="as")
    d.add_argument("--timeout", type=float, default=600.0)
    d.add_argument("--credentials", metavar="DIR", help="run in the secure mode (docs/security.md)")
    add_speculate_arg(d)
    add_latency_arg(d)
    d.set_defaults(func=cmd_demo)
    register_recording_commands(sub)
    register_credentials_command(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        with cpu_latency(getattr(args, "cpu_latency", None)):
            return int(args.func(args))
    except (WorldError, ProtocolError, LatencyError, NetError, RunIdError) as exn:
        print(f"commap {args.command}: error: {exn}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("commap: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
