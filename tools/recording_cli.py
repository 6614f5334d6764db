"""The commands over recorded runs: info, replay, cat, render, recover, export.

:func:`register_recording_commands` adds them to ``commap``'s subparsers. Like ``tools.cli``,
this module prints; the modules it calls return data. Every bad input (not MCAP, empty, another
protocol version, undecodable bytes) is a :class:`~tools.recording.RecordingError`, printed as
one line (``commap <command>: error: ...``) with exit code 1. Other exit codes: ``replay
--verify`` 3 when the replay diverges; ``recover`` 3 when records were lost.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Iterable, Iterator
from functools import wraps
from typing import Any, TypeVar

import zenoh
from tqdm import tqdm

from protocol.errors import ProtocolError

from . import summary
from .cat import lines, raw_lines
from .foxglove import export
from .info import Info, info
from .recording import Recording, RecordingError, open_recording
from .recover import EXIT_NOTHING_READ, recover
from .replay import republish, verify
from .runtime.net import DEFAULT_ENDPOINT, zenoh_config

EXIT_OK, EXIT_ERROR, EXIT_DIVERGED = 0, 1, 3
T = TypeVar("T")
Command = Callable[[argparse.Namespace], int]


def _guarded(name: str, fail: int = EXIT_ERROR) -> Callable[[Command], Command]:
    def wrap(fn: Command) -> Command:
        @wraps(fn)
        def run(args: argparse.Namespace) -> int:
            try:
                return fn(args)
            except (RecordingError, ProtocolError) as exn:
                print(f"commap {name}: error: {exn}", file=sys.stderr)
                return fail
            except BrokenPipeError:  # `commap cat ... | head`
                sys.stderr.close()
                return EXIT_OK

        return run

    return wrap


def _progress(it: Iterable[T], total: int, unit: str) -> Iterator[T]:
    return iter(tqdm(it, total=total, unit=unit, file=sys.stderr, disable=not sys.stderr.isatty()))


# ---- info ------------------------------------------------------------------------------------


def summary_lines(i: Info) -> list[str]:
    """The lines ``commap demo`` prints for a run (``tools.cli.format_summary``), from ``i``."""
    if i.reached or i.outcome == "stopped at the step cap":
        outcome = "reached the goal" if i.reached else "stopped at the step cap"
        head = f"{outcome} in {i.steps} steps"
    else:  # aborted or cut off: not a line the demo prints
        head = f"{i.outcome}, after {i.steps} steps"
    return summary.summary_lines(
        head,
        i.cost,
        i.abstractions,
        i.paper_bits,
        i.payload_bytes,
        i.path_bits,
        i.path_bytes,
        i.fi_bits,
        i.steps,
        i.tcp,
    )


def _framework_rows(i: Info) -> list[str]:
    """Σ n_θ, padded payload bits and r_bits of this run's framework, of FI and of U."""

    def row(name: str, msgs: int, bits: int, nbytes: int) -> str:
        r = f"{bits / i.fi_route_bits:.3f}" if i.fi_route_bits else "-"
        return f"  {name:<18}{msgs:>9}{bits:>9}{8 * nbytes:>14}{8 * nbytes - bits:>9}{r:>8}"

    head = f"  {'framework':<18}{'messages':>9}{'Σ n_θ':>9}{'payload bits':>14}{'padding':>9}"
    rows = [
        head + f"{'r_bits':>8}",
        row(f"{i.mode.upper()} (recorded)", i.abstractions, i.paper_bits, i.payload_bytes),
    ]
    if i.mode != "fi":
        rows.append(row("FI (same trail)", i.fi_route_messages, i.fi_route_bits, i.fi_route_bytes))
    if i.mode != "u":
        rows.append(row("U", 0, 0, 0))
    return rows


def _robot_rows(i: Info) -> list[str]:
    sends = {
        "world": "hello, sense, end",
        "seeker": "path, move, report",
        "supporter": "abstraction, report",
    }
    link = {
        "seeker": f"{i.path_bits} (paths)",
        "supporter": f"{i.paper_bits} (Σ n_θ)",
        "world": "-",
    }
    rows = [
        f"  {'robot':<10}{'publishes':<21}{'messages':>9}{'bytes':>9}  {'link bits':<16}"
        f"{'TCP sent':>9}{'received':>10}"
    ]
    for role, r in i.robots.items():
        tcp = i.tcp.get(role, {})
        sent, got = tcp.get("bytes_sent"), tcp.get("bytes_received")
        rows.append(
            f"  {role:<10}{sends[role]:<21}{r['messages']:>9}{r['bytes']:>9}  {link[role]:<16}"
            f"{'-' if sent is None else sent:>9}{'-' if got is None else got:>10}"
        )
    return rows


def format_info(i: Info) -> list[str]:
    versions = ", ".join(f"{k} {v}" for k, v in i.versions.items())
    state = "finished by its writer" if i.complete else f"NOT finished: {i.stop}"
    out = [
        f"run {i.run_id} · scenario {i.scenario} · mode {i.mode.upper()} · protocol "
        f"{i.protocol_version} · {versions}",
        f"file {i.file}: {i.file_bytes} B, {state}",
        f"duration {i.duration_s:.3f} s · {i.ticks} ticks · {i.outcome}",
        "",
        "summary (as `commap demo` prints it; recomputed from the recorded bytes):",
        *(f"  {line}" for line in summary_lines(i)),
    ]
    if i.summary_agrees is not None:
        out.append(
            "  the writer's summary metadata agrees"
            if i.summary_agrees
            else "  WARNING: the writer's summary metadata differs from these figures"
        )
    out += ["", "topics:", f"  {'topic':<44}{'messages':>9}{'bytes':>9}  encoding"]
    out += [f"  {t.topic:<44}{t.messages:>9}{t.bytes:>9}  {t.encoding}" for t in i.topics]
    out += ["", "supporter → seeker bits by framework, on this run's trail:", *_framework_rows(i)]
    if i.theta_histogram:
        top = max(i.theta_histogram.values())
        out += ["", f"θ histogram ({i.abstractions} abstractions):"]
        out += [
            f"  {k:<16}{v:>5}  {'█' * max(1, round(30 * v / top))}"
            for k, v in i.theta_histogram.items()
        ]
    out += ["", "by robot (payloads published; TCP bytes as the robot's kernel counted them):"]
    out += _robot_rows(i)
    out += [
        "",
        f"Path messages: {i.paths}, {i.path_bits} bits, {i.path_bytes} B "
        f"({8 * i.path_bytes - i.path_bits} padding bits)",
    ]
    return out


@_guarded("info")
def cmd_info(args: argparse.Namespace) -> int:
    rec = open_recording(args.recording)
    i = info(rec)
    if args.json:
        print(json.dumps(i.to_dict(), indent=1))
    else:
        print("\n".join(format_info(i)))
    _notes("info", rec)
    return EXIT_OK


def _notes(name: str, rec: Recording) -> None:
    """One line per message left out of the run (a stranger's or malformed bytes)."""
    for f in rec.faults.values():
        print(f"commap {name}: note: {rec.path}: {f}; left out", file=sys.stderr)


# ---- replay ----------------------------------------------------------------------------------


@_guarded("replay")
def cmd_replay(args: argparse.Namespace) -> int:
    rec = open_recording(args.recording)
    if args.verify:
        v = verify(rec)
        if v.divergence is not None:
            print(
                f"commap replay: {rec.path}: DIVERGED at {v.divergence} "
                f"(after {v.ticks} identical ticks, {v.messages} messages)",
                file=sys.stderr,
            )
            return EXIT_DIVERGED
        note = (
            "" if v.ended else " (the run was not finished: no End recorded; verified up to there)"
        )
        print(
            f"{rec.path}: verified {v.ticks} ticks: {v.messages} messages byte for byte and "
            f"{v.estimates} estimates exactly{note}"
        )
        return EXIT_OK
    conf = zenoh_config(args, router=args.listen is not None)
    n = sum(1 for m in rec.messages if m.suffix)
    with zenoh.open(conf) as session:
        while True:
            sent = sum(
                1
                for _ in _progress(
                    republish(rec, session, args.rate, args.run_id, args.wait), n, "msg"
                )
            )
            print(f"republished {sent} messages of {rec.path}", file=sys.stderr)
            if not args.loop:
                return EXIT_OK


# ---- cat, render, recover, export ------------------------------------------------------------


@_guarded("cat")
def cmd_cat(args: argparse.Namespace) -> int:
    rec = None if args.raw else open_recording(args.recording)
    docs: Iterator[dict[str, Any]] = (
        raw_lines(args.recording, args.topics) if rec is None else lines(rec, args.topics)
    )
    for doc in docs:
        sys.stdout.write(json.dumps(doc, ensure_ascii=False) + "\n")
    if rec is not None:
        _notes("cat", rec)
    return EXIT_OK


@_guarded("render")
def cmd_render(args: argparse.Namespace) -> int:
    # imported here, not at the top: every commap process (the robots too) imports this module,
    # and only `render` needs matplotlib, whose import costs about half a second
    from .render import render

    rec = open_recording(args.recording)
    res = render(rec, args.out, args.tick, args.gif, args.dpi)
    what = f"{len(res.pngs)} PNG" + ("s" if len(res.pngs) != 1 else "")
    print(f"{what} in {args.out}" + (f"; animation {res.gif}" if res.gif else ""))
    _notes("render", rec)
    return EXIT_OK


@_guarded("recover", fail=EXIT_NOTHING_READ)
def cmd_recover(args: argparse.Namespace) -> int:
    r = recover(args.broken, args.fixed)
    if r.complete:
        print(f"{r.source} was complete: copied {r.messages} messages to {r.target}; nothing lost")
    else:
        print(
            f"recovered {r.messages} messages ({r.records} records, {r.readable_bytes} of "
            f"{r.source_bytes} B) from {r.source} into {r.target}; reading stopped: {r.stop}"
        )
    return r.exit_code


@_guarded("export")
def cmd_export(args: argparse.Namespace) -> int:
    e = export(open_recording(args.recording), args.out)
    views = ", ".join(f"{t} ({n})" for t, n in e.added.items())
    print(f"{e.path}: {e.copied} recorded messages and Foxglove views {views}")
    return EXIT_OK


def register_recording_commands(sub: Any) -> None:
    """Add info, replay, cat, render, recover and export to ``commap``'s subparsers."""
    p = sub.add_parser("info", help="a recording's run, topics and bit accounting")
    p.add_argument("recording", help="an MCAP file written by commap world / demo")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("replay", help="verify a recording with fresh agents, or republish it")
    p.add_argument("recording")
    how = p.add_mutually_exclusive_group(required=True)
    how.add_argument(
        "--verify",
        action="store_true",
        help="replay with fresh agents; exit 3 at the first divergence",
    )
    how.add_argument("--republish", action="store_true", help="publish it on its Zenoh keys")
    p.add_argument(
        "--connect",
        default=DEFAULT_ENDPOINT,
        help=f"a Zenoh router to publish through (default {DEFAULT_ENDPOINT})",
    )
    p.add_argument("--listen", help="be the router instead, listening here (subscribers connect)")
    p.add_argument("--config", help="a Zenoh JSON5 config file, applied before the flags")
    p.add_argument("--rate", type=float, default=1.0, help="pace × R (default 1: as recorded)")
    p.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C")
    p.add_argument("--run-id", help="publish under commap/<ID>/ instead of the recorded run id")
    p.add_argument(
        "--wait",
        type=float,
        default=5.0,
        help="seconds to wait for a subscriber before starting (default 5)",
    )
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("cat", help="every message decoded, one JSON object per line")
    p.add_argument("recording")
    p.add_argument(
        "--topics",
        nargs="+",
        metavar="PATTERN",
        help="keys or suffixes to keep (shell patterns: path, 'sense/*', ...)",
    )
    p.add_argument("--raw", action="store_true", help="bytes in hex, no decoding")
    p.set_defaults(func=cmd_cat)

    p = sub.add_parser("render", help="pictures of a run (the paper's Fig. 5): PNGs and a GIF")
    p.add_argument("recording")
    p.add_argument("--out", required=True, help="directory for the images")
    p.add_argument("--tick", type=int, help="only this tick (default: one PNG per tick)")
    p.add_argument("--gif", action="store_true", help="also an animated GIF of every tick")
    p.add_argument("--dpi", type=int, default=90)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("recover", help="a finished, indexed copy of a truncated recording")
    p.add_argument("broken")
    p.add_argument("fixed")
    p.set_defaults(func=cmd_recover)

    p = sub.add_parser("export", help="a copy with Foxglove views (foxglove.Grid, PosesInFrame)")
    p.add_argument("recording")
    p.add_argument("out")
    p.set_defaults(func=cmd_export)
