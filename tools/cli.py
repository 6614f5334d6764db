"""The ``commap`` command line: the parser, the registry of commands, the error handling.

A command lives in a module with a ``register(sub)`` function that adds its subparser (with
``tools.cliutil.command``) and sets ``func``; adding one is a line in :data:`COMMANDS`. Those
modules import only argparse-level code at the top, so ``commap --help`` stays instant; each
command imports what it needs when it runs. Only the command modules print.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys

from .cliutil import (
    EXIT_ERROR,
    EXIT_USAGE,
    MODES_TEXT,
    Formatter,
    Parser,
    UsageError,
    add_global_flags,
)

# The modules whose register(sub) adds commands, in the order `commap --help` lists them.
COMMANDS = (
    "tools.commands.network",  # demo, world, seeker, supporter
    "tools.commands.episodes",  # run, experiment, sweep
    "tools.commands.studies",  # suite, seeds
    "tools.commands.maps",  # map, scenario new
    "tools.recording.cli",  # info, doctor, replay, cat, filter, render, recover, export
    "tools.recording.records_cli",  # list, get, du
)

DESCRIPTION = (
    """\
Communication-aware map compression for online path-planning (Psomiadis, Maity & Tsiotras).
A Seeker robot plans on a map it has never seen; a Supporter flies ahead and sends it, each
step, a compressed abstraction of what it senses, chosen against the Seeker's path.

"""
    + MODES_TEXT
    + """

examples:
  commap demo                                  world, seeker, supporter on this machine
  commap run --scenario maze --mode fi         one episode in one process
  commap experiment --sims 500 --plot figs/    the paper's Table I and figures
  commap info runs/RUN.mcap                    what a recording holds, recomputed from its bytes
  commap doctor runs/RUN.mcap                  is the file whole (structure, every CRC)?
"""
)

EPILOG = """\
exit codes: 0 done; 1 error (one line saying what and how to fix it); 2 a peer was lost or
the run was interrupted; 3 not the hoped-for result (step cap, replay diverged, records lost,
doctor found problems); 4 the goal was reached only through walls; 64 usage error (bad
option, output exists without --force).
Each command has its own --help."""

OUR_LOGGERS = ("world", "tools", "seeker", "supporter", "protocol")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("commap")
    except PackageNotFoundError:
        return "unknown"


class _Version(argparse.Action):
    """``--version`` that reads the installed version only when asked."""

    def __init__(self, option_strings: list[str], dest: str, **kw: object) -> None:
        super().__init__(option_strings, dest, nargs=0, help="print the version and exit")

    def __call__(self, parser: argparse.ArgumentParser, *args: object, **kw: object) -> None:
        print(f"commap {_version()}")
        parser.exit()


def build_parser() -> Parser:
    p = Parser(prog="commap", description=DESCRIPTION, epilog=EPILOG, formatter_class=Formatter)
    p.add_argument("--version", action=_Version)
    add_global_flags(p)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=Parser)
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return p


def _logging(command: str, verbose: bool, quiet: bool) -> None:
    if verbose:
        logging.basicConfig(level=logging.DEBUG, format="%(levelname)s %(name)s: %(message)s")
        return
    logging.basicConfig(level=logging.WARNING, format=f"commap {command}: %(message)s")
    for name in OUR_LOGGERS:  # our status lines (INFO), not every library's
        logging.getLogger(name).setLevel(logging.WARNING if quiet else logging.INFO)


def _quiet_pipe() -> None:
    """stdout's reader went away (``commap cat ... | head``): exit without a traceback."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except OSError:
        pass


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _logging(args.command, args.verbose, args.quiet)
    from protocol.errors import ProtocolError
    from protocol.keys import RunIdError
    from world.errors import WorldError

    from .experiments.cluster import ClusterError
    from .runtime.latency import LatencyError, cpu_latency
    from .runtime.net import BadEndpoint, NetError

    name = f"commap {args.command}"
    try:
        with cpu_latency(getattr(args, "cpu_latency", None)):
            code = int(args.func(args))
        sys.stdout.flush()
        return code
    except (UsageError, BadEndpoint) as exn:
        print(f"{name}: error: {exn}", file=sys.stderr)
        return EXIT_USAGE
    except (WorldError, ProtocolError, LatencyError, ClusterError, NetError, RunIdError) as exn:
        print(f"{name}: error: {exn}", file=sys.stderr)
        return EXIT_ERROR
    except OSError as exn:
        if isinstance(exn, BrokenPipeError):
            _quiet_pipe()
            return 0
        where = f"{exn.filename}: " if exn.filename else ""
        print(f"{name}: error: {where}{exn.strerror or exn}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
