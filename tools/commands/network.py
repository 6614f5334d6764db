"""``commap world``, ``seeker``, ``supporter`` and ``demo``: a run as processes over Zenoh.

The world and the robots log what they are doing (INFO, printed unless ``--quiet``): where the
world listens, whom it waits for, the tick every few seconds; when a robot joined and how the run
ended. Zenoh and the agents are imported by the commands, not at the top (``--help`` is instant).
"""

from __future__ import annotations

import argparse
import functools
import json
import signal
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from ..cliutil import (
    EXIT_OK,
    EXIT_PEER_LOST,
    EXIT_THROUGH_WALLS,
    UsageError,
    add_force_arg,
    add_mode_arg,
    add_scenario_arg,
    check_output,
    command,
    new_run_id,
    positive_float,
    seconds_float,
)
from ..runtime.latency import add_latency_arg
from ..runtime.net import add_network_args

if TYPE_CHECKING:
    from protocol.config import RunConfig
    from world.node import WorldResult

    from ..runtime.robot import Node


def _on_sigterm(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def format_summary(res: WorldResult) -> list[str]:
    from ..summary import summary_lines

    ep = res.episode
    lines = summary_lines(
        f"{ep.outcome} in {ep.steps} steps",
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
    from .episodes import team_lines

    lines += team_lines(ep)
    if res.record:
        lines.append(f"recording: {res.record}")
    return lines


def say(line: str) -> None:
    """A status line of the world (stderr, so stdout keeps the summary)."""
    print(f"commap world: {line}", file=sys.stderr, flush=True)


def cmd_world(args: argparse.Namespace) -> int:
    from protocol.keys import RunIdError, check_run_id

    try:
        run_id = check_run_id(args.run_id or new_run_id("run"))
    except (ValueError, RunIdError) as exn:
        raise UsageError(f"--run-id: {exn}") from None
    record = args.record if args.record is not None else f"runs/{run_id}.mcap"
    check_output(record or None, args.force)
    check_output(args.summary, args.force)
    from world.errors import PeerLost
    from world.node import serve_world
    from world.scenario import load_scenario

    from ..runtime.net import open_router, open_to_its_network, zenoh_config
    from .episodes import episode_dict

    scen = load_scenario(args.scenario)
    args.team = (len(scen.seekers), 0 if args.mode == "u" else len(scen.routes), scen.team)
    conf = zenoh_config(args, router=True)
    signal.signal(signal.SIGTERM, _on_sigterm)

    def listen() -> Any:  # the status line once the port is really ours
        session = open_router(conf, args.listen, args.connect)
        warning = open_to_its_network(args)
        if warning:  # said even with --quiet: the run is open to its network
            print(warning, file=sys.stderr, flush=True)
        if not args.quiet:
            where = f"recording to {record}" if record else "not recording"
            say(f"run {run_id}, listening on {args.listen}, {where}")
        return session

    try:
        res = serve_world(
            scen,
            args.mode,
            listen,
            run_id,
            record or None,
            args.pace,
            args.join_timeout,
            args.peer_timeout,
            say,
            overwrite=args.force,
        )
    except PeerLost as exn:
        print(f"commap world: peer lost: {exn}", file=sys.stderr)
        return EXIT_PEER_LOST
    except KeyboardInterrupt:
        where = f"; recording finished at {record}" if record else ""
        print(f"commap world: stopped by a signal{where}", file=sys.stderr)
        return EXIT_PEER_LOST
    print(f"run {run_id}: " + "\n  ".join(format_summary(res)), flush=True)
    if args.summary:
        ep = res.episode
        doc = {
            "run_id": run_id,
            "fi_bits": res.fi_bits,
            "reports": res.reports,
            "record": res.record,
            **episode_dict(ep),
            "payloads": [p.hex() for p in ep.payloads],
            "tick_seconds": ep.tick_seconds,
        }
        with open(args.summary, "w" if args.force else "x") as fh:
            json.dump(doc, fh, indent=1)
    return EXIT_THROUGH_WALLS if res.episode.infeasible else EXIT_OK


def _index(text: str) -> int:
    """A robot's --index: 0 to MAX_TEAM - 1 (argparse reports anything else, exit 64)."""
    from protocol.config import MAX_TEAM

    if not text.isdigit() or int(text) >= MAX_TEAM:
        raise argparse.ArgumentTypeError(f"{text!r} is not an index from 0 to {MAX_TEAM - 1}")
    return int(text)


def cmd_robot(args: argparse.Namespace) -> int:
    from protocol.keys import RunIdError, check_run_id
    from seeker.node import SeekerNode
    from supporter.node import SupporterNode

    from ..runtime.net import zenoh_config
    from ..runtime.robot import run_robot

    make: Callable[[RunConfig], Node] = functools.partial(SeekerNode, index=args.index)
    if args.command == "supporter":
        make = functools.partial(SupporterNode, speculate=not args.no_speculate, index=args.index)
    try:
        run_id = check_run_id(args.run_id) if args.run_id is not None else None
    except (ValueError, RunIdError) as exn:
        raise UsageError(f"--run-id: {exn}") from None
    conf = zenoh_config(args, router=False)
    signal.signal(signal.SIGTERM, _on_sigterm)
    if not args.quiet:
        print(
            f"commap {args.command}: waiting for a world's hello at {args.connect}",
            file=sys.stderr,
            flush=True,
        )
    try:
        return run_robot(
            args.command,
            make,
            conf,
            args.connect,
            run_id,
            args.join_timeout,
            args.peer_timeout,
            args.index,
        )
    except KeyboardInterrupt:
        print(f"commap {args.command}: stopped by a signal", file=sys.stderr)
        return EXIT_PEER_LOST


def cmd_demo(args: argparse.Namespace) -> int:
    from ..demo import run_demo

    t0 = time.perf_counter()
    code, text, _ = run_demo(
        args.scenario,
        args.mode,
        args.timeout,
        speculate=not args.no_speculate,
        credentials=args.credentials,
    )
    print(text)
    how = " in the secure mode (mTLS, per-role access control)" if args.credentials else ""
    from world.scenario import load_scenario

    scen = load_scenario(args.scenario)
    robots = len(scen.seekers) + (0 if args.mode == "u" else len(scen.routes))
    procs = (
        f"{1 + robots} processes (the world and every robot of the team)"
        if scen.team
        else "two processes (world, seeker: U has no Supporter)"
        if args.mode == "u"
        else "three processes (world, seeker, supporter)"
    )
    print(f"demo: {procs} over Zenoh on loopback{how}, {time.perf_counter() - t0:.1f} s in all")
    return code


def add_speculate_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--no-speculate",
        action="store_true",
        help="the Supporter does no work ahead of the Seeker's path (same bytes, slower ticks)",
    )


def register(sub: Any) -> None:
    w = command(sub, "world", "the world: truth, clock, sensing, Zenoh router and recorder")
    add_scenario_arg(w)
    add_mode_arg(w)
    w.add_argument(
        "--record",
        metavar="FILE",
        help="the MCAP recording (default runs/<run-id>.mcap; '' for none)",
    )
    w.add_argument(
        "--pace",
        type=seconds_float,
        default=0.0,
        help="minimum seconds per tick (for people watching)",
    )
    w.add_argument("--summary", metavar="FILE", help="write the run's summary to this JSON file")
    add_force_arg(w)
    add_network_args(w, router=True)
    add_latency_arg(w)
    w.set_defaults(func=cmd_world)
    for role in ("seeker", "supporter"):
        r = command(sub, role, f"the {role} robot (needs only the world's endpoint)")
        r.add_argument(
            "--index",
            type=_index,
            default=0,
            help=f"which {role} of the scenario's team this is (from 0; a pair's is 0)",
        )
        if role == "supporter":
            add_speculate_arg(r)
        add_network_args(r, router=False)
        add_latency_arg(r)
        r.set_defaults(func=cmd_robot)
    d = command(
        sub,
        "demo",
        "world, seeker and supporter as three processes on this machine (two in mode u)",
    )
    add_scenario_arg(d)
    add_mode_arg(d)
    d.add_argument(
        "--timeout", type=positive_float, default=600.0, help="seconds before the demo gives up"
    )
    d.add_argument("--credentials", metavar="DIR", help="run in the secure mode (docs/security.md)")
    add_speculate_arg(d)
    add_latency_arg(d)
    d.set_defaults(func=cmd_demo)
    from ..runtime.credentials_cli import register_credentials_command

    register_credentials_command(sub)
