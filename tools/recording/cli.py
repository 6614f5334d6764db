"""The commands over recorded runs: info, doctor, replay, cat, filter, render, recover, export.

:func:`register` adds them to ``commap``'s subparsers (``tools.cli.COMMANDS``). Like the other
command modules, this one prints; what it calls returns data, and is imported only when the
command runs (``commap --help`` imports none of it). Every bad input (not MCAP, empty, damaged,
another protocol version, undecodable bytes) is a :class:`~tools.recording.model.RecordingError`,
printed as one line (``commap <command>: error: ...``) with exit code 1. Other exit codes:
``replay --verify`` 3 when the replay diverges; ``recover`` 3 when records were lost;
``doctor`` 3 when it found a problem; 64 a usage error: a bad option value, an option that does
not fit the recording (:class:`~tools.recording.model.OptionError`: ``render --tick 999``, a
selection that keeps nothing), an output that exists without ``--force``. ``info``,
``cat``, ``render`` and ``replay --verify`` read a recording that holds messages left out of the
run (malformed, unexpected, duplicated: :mod:`tools.recording.grouping`) to the end, print one
``problem`` line per message on stderr (and ``info --json`` lists them), and exit 3: read, with
problems (docs/tools.md, "Messages left out").
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Iterator
from functools import wraps
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..cliutil import (
    EXIT_ERROR,
    EXIT_NOT_AS_HOPED,
    EXIT_OK,
    EXIT_USAGE,
    FOXGLOVE_DEFAULT,
    UsageError,
    add_force_arg,
    check_output,
    check_output_dir,
    command,
    count_int,
    foxglove_endpoint,
    positive_float,
    positive_int,
    progress,
    seconds_float,
)
from ..runtime.net import DEFAULT_ENDPOINT
from .selection import ticks_arg, time_arg

if TYPE_CHECKING:
    from .model import Recording

Command = Callable[[argparse.Namespace], int]
EXIT_NOTHING_READ = 1
REPUBLISH_WAIT_S = 5.0  # for a Zenoh subscriber to be known (DESIGN.md §5)
FOXGLOVE_WAIT_S = 300.0  # for a person to open Foxglove and connect
DISTRO_NOTE = "Jazzy message definitions, bag format 9"
EXIT_READ_WITH_PROBLEMS = EXIT_NOT_AS_HOPED  # every output made, some messages left out


def _guarded(name: str, fail: int = EXIT_ERROR) -> Callable[[Command], Command]:
    def wrap(fn: Command) -> Command:
        @wraps(fn)
        def run(args: argparse.Namespace) -> int:
            from protocol.errors import ProtocolError

            from .model import OptionError, RecordingError

            try:
                return fn(args)
            except OptionError as exn:  # the options do not fit this file: a usage error
                print(f"commap {name}: error: {exn}", file=sys.stderr)
                return EXIT_USAGE
            except (RecordingError, ProtocolError) as exn:
                print(f"commap {name}: error: {exn}", file=sys.stderr)
                return fail

        return run

    return wrap


def _bar(
    args: argparse.Namespace, unit: str, desc: str
) -> Callable[[Iterator[Any], int], Iterator[Any]]:
    return lambda it, n: progress(it, n, unit, args.quiet, desc)


@_guarded("info")
def cmd_info(args: argparse.Namespace) -> int:
    from .info import info
    from .model import open_recording
    from .show import format_info

    rec = open_recording(args.recording)
    if rec.config.team:
        return _team_info(args, rec)
    i = info(rec)
    if args.json:
        print(json.dumps(i.to_dict(), indent=1))
    else:
        print("\n".join(format_info(i)))
        for w in i.warnings:
            print(f"commap info: warning: {w} (see `commap doctor`)", file=sys.stderr)
    return _problems("info", rec)


def _team_info(args: argparse.Namespace, rec: Recording) -> int:
    """A team's recording: the bits per link and in total (tools.recording.team)."""
    from .team import accounting

    t = accounting(rec)
    if args.json:
        print(json.dumps(t.to_dict(), indent=1))
        return EXIT_OK
    cfg = rec.config
    print(
        f"{rec.path}: run {rec.run_id}, a team of {len(cfg.seekers)} Seekers and "
        f"{cfg.supporters} Supporters, mode {cfg.mode.upper()}"
    )
    for i, n in sorted(t.seekers.items()):
        print(f"  seeker/{i}: {n} ticks")
    for (j, i), v in sorted(t.links.items()):
        print(
            f"  supporter/{j} → seeker/{i}: {v['abstractions']} abstractions, "
            f"{v['paper_bits']} paper bits (Σ n_θ), {v['payload_bytes']} payload bytes"
        )
    print(f"  all links: {t.paper_bits} paper bits, {t.payload_bytes} payload bytes")
    if t.summary_agrees is not None:
        print(f"  the writer's summary {'agrees' if t.summary_agrees else 'DIFFERS'}")
    return EXIT_OK if t.summary_agrees is not False else EXIT_NOT_AS_HOPED


def _problems(name: str, rec: Recording, code: int = EXIT_OK) -> int:
    """One line per message left out of the run (a stranger's, malformed or unexpected bytes)
    and per message a tick lacks; the exit code: ``code``, or 3 if there was any."""
    found = rec.problems()
    for f in found:
        how = "left out" if f.msg is not None else "not in the recording"
        print(f"commap {name}: problem: {rec.path}: {f}; {how}", file=sys.stderr)
    if found:
        print(
            f"commap {name}: {rec.path}: read with {len(found)} problem"
            f"{'s' if len(found) > 1 else ''} (exit {EXIT_READ_WITH_PROBLEMS}); the rest is as "
            "recorded",
            file=sys.stderr,
        )
    return EXIT_READ_WITH_PROBLEMS if found else code


def cmd_doctor(args: argparse.Namespace) -> int:
    from .doctor import diagnose

    d = diagnose(args.recording)
    for line in d.problems:
        print(f"{args.recording}: {line}" if not line.startswith(str(args.recording)) else line)
    if d.ok and not args.quiet:
        what = (
            "a selection made by `commap filter` (not a whole run: its ticks are not checked)"
            if d.partial
            else f"every tick whole up to the Abort; the run was aborted at {d.aborted}"
            if d.aborted is not None
            else "every tick whole, the summary agrees"
        )
        print(
            f"{args.recording}: OK: {d.messages} messages in {d.chunks} chunk{'' if d.chunks == 1 else 's'}, "
            f"{d.crcs_checked} CRCs match, {what}"
        )
    return EXIT_OK if d.ok else EXIT_NOT_AS_HOPED


@_guarded("replay")
def cmd_replay(args: argparse.Namespace) -> int:
    from .model import RecordingError, open_recording
    from .replay import republish, verify

    rec = open_recording(args.recording)
    if args.foxglove is not None:
        return _replay_foxglove(args, rec)
    if args.verify and rec.config.team:
        from .team import verify as verify_team

        t = verify_team(rec)
        if t.divergence is not None:
            print(f"commap replay: {rec.path}: DIVERGED at {t.divergence}", file=sys.stderr)
            return EXIT_NOT_AS_HOPED
        print(f"{rec.path}: verified a team: {t.messages} robot messages byte for byte")
        return EXIT_OK
    if args.verify:
        rec.require_whole("replay --verify")
        v = verify(rec, _bar(args, "tick", "verify"))
        if v.divergence is not None:
            print(
                f"commap replay: {rec.path}: DIVERGED at {v.divergence} "
                f"(after {v.ticks} identical ticks, {v.messages} messages)",
                file=sys.stderr,
            )
            _problems("replay", rec)
            return EXIT_NOT_AS_HOPED
        for c in v.contradictions:
            print(f"commap replay: {c}", file=sys.stderr)
        if v.contradictions:
            n = len(v.contradictions)
            print(
                f"commap replay: {rec.path}: the agents reproduced every byte of {v.ticks} ticks, "
                f"but {n} recorded field{'s' if n > 1 else ''} contradict{'s' if n == 1 else ''} "
                "the rest of the recording (above): it is not evidence of this run",
                file=sys.stderr,
            )
            _problems("replay", rec)
            return EXIT_NOT_AS_HOPED
        note = (
            "" if v.ended else " (the run was not finished: no End recorded; verified up to there)"
        )
        from .grouping import ticks

        run = ticks(rec)
        if run.abort is not None and run.end is None:
            note = f" up to the Abort (the run was aborted: {run.abort.reason})"
        print(
            f"{rec.path}: verified {v.ticks} ticks: {v.messages} messages byte for byte and "
            f"{v.estimates} estimates exactly{note}"
            + (" (the messages left out excepted)" if rec.problems() else "")
        )
        return _problems("replay", rec)
    import zenoh

    from ..runtime.net import zenoh_config

    if args.listen is not None:  # the router itself: it joins no other router
        args.connect = []
    else:
        args.connect = args.connect or DEFAULT_ENDPOINT
    conf = zenoh_config(args, router=args.listen is not None)
    n = sum(1 for m in rec.messages if m.suffix)
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exn:
        where = f"listen on {args.listen}" if args.listen else f"reach a router at {args.connect}"
        raise RecordingError(
            f"cannot {where} ({exn}); start `commap world` or a zenohd there, or give --listen"
        ) from None
    with session:
        while True:
            wait = REPUBLISH_WAIT_S if args.wait is None else args.wait
            it = republish(rec, session, args.rate, args.run_id, wait)
            sent = sum(1 for _ in progress(it, n, "msg", args.quiet, "republish"))
            print(f"republished {sent} messages of {rec.path}", file=sys.stderr)
            if not args.loop:
                return EXIT_OK


def _replay_foxglove(args: argparse.Namespace, rec: Any) -> int:
    """``replay --foxglove``: the recording's views at its pace, to Foxglove clients."""
    from .feed import LiveError, exposure_warning, parse_endpoint
    from .live import LINGER_S, Server, serve_recording

    rec.require_whole("replay --foxglove")

    host, port = parse_endpoint(args.foxglove)  # checked when parsed
    try:
        server = Server(host, port)
    except LiveError as exn:
        print(f"commap replay: error: {exn}", file=sys.stderr)
        return EXIT_ERROR
    try:
        warning = exposure_warning(host, server.port)
        if warning:
            print(f"commap replay: {warning}", file=sys.stderr, flush=True)
        wait = FOXGLOVE_WAIT_S if args.wait is None else args.wait
        if not args.quiet:
            print(
                f"commap replay: serving {rec.path} on ws://{host}:{server.port} (Foxglove: Open "
                f"connection, Foxglove WebSocket); waiting up to {wait:.0f} s for a client",
                file=sys.stderr,
                flush=True,
            )

        def passed(n: int) -> None:
            if not args.quiet:
                print(f"commap replay: pass {n} of {rec.path} done", file=sys.stderr, flush=True)

        sent = serve_recording(rec, server, args.rate, args.loop, wait, passed)
        time.sleep(LINGER_S)
        print(f"served {sent} Foxglove view messages of {rec.path}", file=sys.stderr)
    finally:
        server.stop()
    return _problems("replay", rec)


def _check_times(args: argparse.Namespace) -> None:
    s, e = args.start, args.end
    if s is not None and e is not None and s.relative == e.relative and e.ns <= s.ns:
        raise UsageError(f"--end {e.text} is not after --start {s.text}; give start < end")


def _times(args: argparse.Namespace, rec: Recording) -> Any:
    from .selection import time_range

    return time_range(args.start, args.end, min((m.log_time for m in rec.messages), default=0))


def _render_team(args: argparse.Namespace, rec: Recording) -> int:
    """A team's run: one PNG of one tick (a panel per Seeker; tools.recording.team_render)."""
    from .model import OptionError
    from .team_render import render_team

    if Path(args.out).suffix.lower() != ".png" or args.gif:
        raise OptionError(
            f"--out {args.out}: a team's recording is drawn as one FILE.png (one tick, --tick T); "
            "frames and animations are for a pair's only so far"
        )
    if Path(args.out).exists() and not args.force:
        raise OptionError(f"--out {args.out} exists; choose another file or give --force")
    path, tick = render_team(rec, args.out, args.tick, args.dpi)
    print(f"{path}: tick {tick}")
    return EXIT_OK


@_guarded("cat")
def cmd_cat(args: argparse.Namespace) -> int:
    _check_times(args)
    from .cat import limited, lines, raw_lines
    from .model import open_recording

    rec = None if args.raw else open_recording(args.recording)
    docs: Iterator[dict[str, Any]] = (
        raw_lines(args.recording, args.topics, args.ticks, args.start, args.end)
        if rec is None
        else lines(rec, args.topics, args.ticks, _times(args, rec))
    )
    for doc in limited(docs, args.limit):
        if "damaged" in doc:
            for p in doc["damaged"]:
                print(f"commap cat: warning: {args.recording}: damaged: {p}", file=sys.stderr)
        sys.stdout.write(json.dumps(doc, ensure_ascii=False) + "\n")
    return _problems("cat", rec) if rec is not None else EXIT_OK


@_guarded("filter")
def cmd_filter(args: argparse.Namespace) -> int:
    check_output(args.out, args.force, inputs=[args.recording])
    _check_times(args)
    from .filter import EmptySelection, filter_recording
    from .grouping import ticks
    from .model import OptionError, open_recording

    rec = open_recording(args.recording)
    try:
        f = filter_recording(rec, args.out, args.topics, args.ticks, args.force, _times(args, rec))
    except EmptySelection as exn:
        raise OptionError(str(exn)) from None
    how = "a whole run from tick 0" if f.whole else "a selection (see `commap info`)"
    print(f"{f.path}: kept {f.kept} messages, dropped {f.dropped}: {how}")
    # the copy is made either way; the source's left-out messages are named as every reader does
    if not rec.partial:
        ticks(rec)
    return _problems("filter", rec)


@_guarded("render")
def cmd_render(args: argparse.Namespace) -> int:
    if Path(args.out).suffix.lower() not in (".png", ".gif"):  # render.ONE_FILE: no matplotlib
        check_output_dir(args.out)
    from .model import open_recording
    from .render import render  # matplotlib: only this command imports it

    rec = open_recording(args.recording)
    if rec.config.team:
        return _render_team(args, rec)
    res = render(
        rec, args.out, args.tick, args.gif, args.dpi, args.force, _bar(args, "tick", "render")
    )
    parts = []
    if Path(args.out).suffix.lower() == ".png":
        parts.append(f"{res.pngs[0]}: tick {res.ticks - 1 if args.tick is None else args.tick}")
    elif res.pngs:
        parts.append(
            f"{len(res.pngs)} PNG" + ("s" if len(res.pngs) != 1 else "") + f" in {args.out}"
        )
    if res.gif:
        parts.append(f"animation {res.gif}")
    print("; ".join(parts))
    return _problems("render", rec)


@_guarded("recover", fail=EXIT_NOTHING_READ)
def cmd_recover(args: argparse.Namespace) -> int:
    check_output(args.fixed, args.force, inputs=[args.broken])
    from .recover import recover

    if not args.quiet and sys.stderr.isatty():
        print(f"commap recover: reading {args.broken}…", file=sys.stderr, flush=True)
    r = recover(args.broken, args.fixed, args.force)
    if r.complete:
        how = "was complete" if r.finished else "lacked only its summary"
        print(f"{r.source} {how}: copied {r.messages} messages to {r.target}; nothing lost")
    else:
        restored = (
            f", {r.restored} schema and channel records taken from its summary section"
            if r.restored
            else ""
        )
        print(
            f"recovered {r.messages} messages ({r.records} records, {r.readable_bytes} of "
            f"{r.source_bytes} B{restored}) from {r.source} into {r.target}; lost: "
            + "; ".join(r.lost)
        )
    return r.exit_code


@_guarded("export")
def cmd_export(args: argparse.Namespace) -> int:
    if args.ros2:
        return _export_ros2(args)
    check_output(args.out, args.force, inputs=[args.recording])
    from .foxglove import export
    from .model import open_recording
    from .views import placement_of

    rec = open_recording(args.recording)
    rec.require_whole("export")
    place, note = placement_of(rec)
    if note:
        print(f"commap export: {note}", file=sys.stderr)
    e = export(rec, args.out, args.force, _bar(args, "msg", "export"), place)
    views = ", ".join(f"{t} ({n})" for t, n in e.added.items())
    print(f"{e.path}: {e.copied} recorded messages and Foxglove views {views}")
    return _problems("export", rec)


def _export_ros2(args: argparse.Namespace) -> int:
    """``export --ros2``: a rosbag2 bag (a directory) of ROS 2 messages."""
    from pathlib import Path

    out = Path(args.out)
    if out.exists() and out.resolve() == Path(args.recording).resolve():
        raise UsageError(f"{out} is this command's input; write the bag to another path")
    if out.exists() and not args.force:
        raise UsageError(f"{out} exists; give another path, or --force to replace it")
    check_output(out.with_name(f".{out.name}.partial"), True)  # its directory is writable
    from .model import open_recording
    from .ros2 import export_ros2
    from .views import placement_of

    rec = open_recording(args.recording)
    rec.require_whole("export --ros2")
    place, note = placement_of(rec)
    if note:
        print(f"commap export: {note}", file=sys.stderr)
    bag = export_ros2(rec, out, args.force, _bar(args, "msg", "export"), place)
    topics = ", ".join(f"{t} ({n})" for t, n in bag.counts.items())
    print(f"{bag.path}: a rosbag2 bag (MCAP, ROS 2 {DISTRO_NOTE}) with {topics}")
    return _problems("export", rec)


def _topics_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--topics",
        nargs="+",
        metavar="PATTERN",
        help="keys or suffixes to keep (shell patterns: path, 'sense/*', ...)",
    )


def _ticks_arg(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument(
        "--ticks",
        type=ticks_arg,
        metavar="A:B",
        help=f"only the {what} of ticks A to B-1 (A:, :B, T)",
    )
    for name, side in (("--start", "at or after"), ("--end", "before")):
        p.add_argument(
            name,
            type=time_arg,
            metavar="TIME",
            help=f"only the {what} logged {side} TIME: nanoseconds, an RFC 3339 date or "
            "+SECONDS after the first message",
        )


def register(sub: Any) -> None:
    """Add the recording commands to ``commap``'s subparsers."""
    rec_help = "an MCAP file written by commap world / demo"
    p = command(sub, "info", "a recording's run, topics, file and bit accounting")
    p.add_argument("recording", help=rec_help)
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.set_defaults(func=cmd_info)

    p = command(
        sub, "doctor", "is a recording whole? structure, every CRC, every tick; a line per problem"
    )
    p.add_argument("recording", help="an MCAP file")
    p.set_defaults(func=cmd_doctor)

    p = command(
        sub, "replay", "verify a recording with fresh agents, republish it, or serve it to Foxglove"
    )
    p.add_argument("recording", help=rec_help)
    how = p.add_mutually_exclusive_group(required=True)
    how.add_argument(
        "--verify",
        action="store_true",
        help="replay with fresh agents; exit 3 at the first divergence",
    )
    how.add_argument("--republish", action="store_true", help="publish it on its Zenoh keys")
    how.add_argument(
        "--foxglove",
        nargs="?",
        const=FOXGLOVE_DEFAULT,
        type=foxglove_endpoint,
        metavar="[HOST:]PORT",
        help="serve its Foxglove views over the Foxglove WebSocket protocol, at the recorded "
        f"pace (without a value: {FOXGLOVE_DEFAULT}; a PORT alone is on loopback)",
    )
    p.add_argument(
        "--connect",
        metavar="ENDPOINT",
        help=f"a Zenoh router to publish through ({DEFAULT_ENDPOINT} if no --listen)",
    )
    p.add_argument(
        "--listen",
        metavar="ENDPOINT",
        help="be the router instead, listening here (subscribers connect)",
    )
    p.add_argument("--config", help="a Zenoh JSON5 config file, applied before the flags")
    p.add_argument(
        "--rate", type=positive_float, default=1.0, help="play at RATE times the recorded pace"
    )
    p.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C")
    p.add_argument("--run-id", help="publish under commap/<ID>/ instead of the recorded run id")
    p.add_argument(
        "--wait",
        type=seconds_float,
        help="seconds to wait for a subscriber before starting (default 5; with --foxglove "
        f"{FOXGLOVE_WAIT_S:.0f}: a person opens Foxglove)",
    )
    p.set_defaults(func=cmd_replay)

    p = command(sub, "cat", "every message decoded, one JSON object per line")
    p.add_argument("recording", help=rec_help)
    _topics_arg(p)
    _ticks_arg(p, "messages")
    p.add_argument(
        "--limit", type=positive_int, metavar="N", help="print at most N messages (the first)"
    )
    p.add_argument(
        "--raw", action="store_true", help="bytes in hex, no decoding (reads damaged files)"
    )
    p.set_defaults(func=cmd_cat)

    p = command(sub, "filter", "a copy of a recording with only some topics, ticks or times")
    p.add_argument("recording", help=rec_help)
    p.add_argument("out", help="the new MCAP file")
    _topics_arg(p)
    _ticks_arg(p, "messages")
    add_force_arg(p)
    p.set_defaults(func=cmd_filter)

    p = command(sub, "render", "pictures of a run (the paper's Fig. 5): PNGs and a GIF")
    p.add_argument("recording", help=rec_help)
    p.add_argument(
        "--out",
        required=True,
        metavar="DIR|FILE.png|FILE.gif",
        help="a directory for the images (a PNG per tick, <run>-tickNNNN.png); FILE.png: one "
        "picture (--tick T, else the last tick); FILE.gif: the animation of every tick alone",
    )
    p.add_argument("--tick", type=count_int, help="only this tick (default: one PNG per tick)")
    p.add_argument("--gif", action="store_true", help="also an animated GIF of every tick (DIR)")
    p.add_argument("--dpi", type=positive_int, default=90, help="resolution of the images")
    add_force_arg(p)
    p.set_defaults(func=cmd_render)

    p = command(sub, "recover", "a finished, indexed copy of a truncated recording")
    p.add_argument("broken", help="an MCAP file, however it ends")
    p.add_argument("fixed", help="the new MCAP file")
    add_force_arg(p)
    p.set_defaults(func=cmd_recover)

    p = command(
        sub, "export", "a copy with Foxglove views, or (--ros2) a rosbag2 bag of ROS 2 messages"
    )
    p.add_argument("recording", help=rec_help)
    p.add_argument("out", help="the new MCAP file (with --ros2: the bag's new directory)")
    p.add_argument(
        "--ros2",
        action="store_true",
        help="write a rosbag2 bag (OccupancyGrid, Path, PoseStamped, String) for ros2 bag play",
    )
    add_force_arg(p)
    p.set_defaults(func=cmd_export)
