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
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from ..cliutil import (
    EXIT_ERROR,
    EXIT_OK,
    EXIT_PEER_LOST,
    EXIT_THROUGH_WALLS,
    UsageError,
    add_force_arg,
    add_foxglove_arg,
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


def _on_signal(signum: int, frame: object) -> None:
    """SIGTERM and SIGINT stop a process as Ctrl-C does, once: a second signal (a terminal's
    Ctrl-C reaches every process of its group, and the demo forwards its own) must not land in
    the middle of the shutdown that closes the recording."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise KeyboardInterrupt


def _stop_on_signals() -> None:
    """SIGTERM, and SIGINT unless it was inherited ignored (a background job of a script: the
    terminal's Ctrl-C is not for it), stop the process as Ctrl-C does (:func:`_on_signal`)."""
    signal.signal(signal.SIGTERM, _on_signal)
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, _on_signal)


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
    from world.scenario import load_scenario

    from ..runtime.net import zenoh_config

    scen = load_scenario(args.scenario)
    args.team = (len(scen.seekers), 0 if args.mode == "u" else len(scen.routes), scen.team)
    conf = zenoh_config(args, router=True)
    feed = _foxglove_feed(args) if args.foxglove is not None else None
    if feed is None and args.foxglove is not None:
        return EXIT_ERROR
    _stop_on_signals()
    try:
        return _serve(args, run_id, record, scen, conf, feed)
    finally:
        if feed is not None:
            feed.close()


def _foxglove_feed(args: argparse.Namespace) -> Any:
    """The live view's server process (``--foxglove``), or None after one line saying why not."""
    from ..recording.feed import Feed, LiveError, exposure_warning, parse_endpoint

    host, port = parse_endpoint(args.foxglove)  # checked when parsed
    try:
        feed = Feed(host, port, say)
    except LiveError as exn:
        print(f"commap world: error: {exn}", file=sys.stderr)
        return None
    warning = exposure_warning(host, feed.port)
    if warning:  # said even with --quiet, as the Zenoh one is
        print(f"commap world: {warning}", file=sys.stderr, flush=True)
    if not args.quiet:
        say(
            f"Foxglove live view on ws://{host}:{feed.port} (Foxglove: Open connection, "
            "Foxglove WebSocket; layout: docs/foxglove/commap-layout.json)"
        )
    return feed


def _serve(
    args: argparse.Namespace, run_id: str, record: str, scen: Any, conf: Any, feed: Any
) -> int:
    from world.errors import PeerLost
    from world.node import serve_world

    from ..runtime.net import open_router, open_to_its_network
    from .episodes import episode_dict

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
            tap=feed,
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
            "world_cpu_seconds": _cpu_seconds(),  # this process's own (benchmarks)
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


def _cpu_seconds() -> float:
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def cmd_robot(args: argparse.Namespace) -> int:
    from ..runtime import kernels

    warm = kernels.start(args.command)  # while it imports, connects and waits for the hello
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
    _stop_on_signals()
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
            warm,
            args.index,
        )
    except KeyboardInterrupt:
        print(f"commap {args.command}: stopped by a signal", file=sys.stderr)
        return EXIT_PEER_LOST


def cmd_demo(args: argparse.Namespace) -> int:
    from ..demo import run_demo

    t0 = time.perf_counter()
    lock = threading.Lock()  # the children's lines come from one thread each: whole lines

    def echo(line: str) -> None:
        with lock:
            sys.stderr.write(line + "\n")
            sys.stderr.flush()

    code, text, _ = run_demo(
        args.scenario,
        args.mode,
        args.timeout,
        speculate=not args.no_speculate,
        credentials=args.credentials,
        echo=None if args.quiet else echo,
        pace_s=args.pace,
    )
    if code:  # what went wrong was said as it happened (or is in ``text`` under --quiet)
        print(text, file=sys.stderr)
        return code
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
    add_foxglove_arg(w, "the run live")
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
    d.add_argument(
        "--pace",
        type=seconds_float,
        default=0.0,
        help="minimum seconds per tick (for people watching)",
    )
    d.add_argument("--credentials", metavar="DIR", help="run in the secure mode (docs/security.md)")
    add_speculate_arg(d)
    add_latency_arg(d)
    d.set_defaults(func=cmd_demo)
    from ..runtime.credentials_cli import register_credentials_command

    register_credentials_command(sub)
