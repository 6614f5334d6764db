"""What every ``commap`` command shares: the help formatter, the exit codes, common options.

Light on purpose: ``commap --help`` imports this and the modules that register commands, never
numpy, scipy, zenoh or the agents (a command imports those when it runs).

Exit codes (README "Exit codes"): 0 done; 1 an error (bad input, a run that could not start),
with a one-line message; 2 a peer was lost (liveliness gone, abort, SIGTERM, Ctrl-C); 3 the
result is not the one hoped for (``run`` at the step cap, ``replay --verify`` diverged,
``recover`` lost records, ``doctor`` found problems); 4 ``run``/``world``: the goal was reached
only by crossing infeasible cells; 64 a usage error (EX_USAGE of sysexits.h:
a bad option or value, an output that exists without ``--force``).

The rule for 64, the same in every command: the command line itself cannot be used — an
unknown option, a value that does not parse or is out of its range (``--ticks 5:x``,
``--seeds 9-3``, ``--frameworks AS:nope``), a value out of the input's range (``render --tick
999`` on a 50-tick run, a selection that keeps no message), an output that exists without
``--force`` or is the command's input. Checked before any work. An input that is not there or
cannot be used — a missing file or scenario, what a file *holds* (not MCAP, damaged, a bad
scenario) — is 1, as a file a command cannot read is in every tool.
"""

from __future__ import annotations

import argparse
import difflib
import os
import re
import secrets
import sys
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

EXIT_OK, EXIT_ERROR, EXIT_PEER_LOST, EXIT_NOT_AS_HOPED, EXIT_USAGE = 0, 1, 2, 3, 64
EXIT_THROUGH_WALLS = 4  # run / world: the goal was reached only through infeasible cells
MODES = ("as", "fi", "u")
MODES_HELP = (
    "as = Abstraction Selection (the paper's framework: the Supporter sends the best compressed "
    "abstraction of its window each step); fi = Fully-Informed (it sends its whole window: the "
    "most bits); u = Uninformed (no Supporter: the Seeker senses only its own window)"
)
MODES_TEXT = """\
frameworks:
  fi  Fully-Informed: the Supporter sends its whole window each step (the most bits)
  as  Abstraction Selection: the paper's framework, the best compressed abstraction each step
  u   Uninformed: no Supporter; the Seeker senses only its own window"""
SCENARIO_HELP = "a built-in scenario (realistic, maze) or a scenario TOML file"
T = TypeVar("T")


class UsageError(Exception):
    """A bad option value found after parsing (exit 64, one line)."""


class Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults shown after every option's help; descriptions and epilogs kept as written."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        # no "(default: None)" / "(default: False)" noise on options that have no default, and
        # no second default on an option whose help already says it
        d = action.default
        if d is None or d is False or d is argparse.SUPPRESS or d == []:
            return action.help
        if action.help and mentions_default(action.help):
            return action.help
        return super()._get_help_string(action)


def mentions_default(text: str) -> bool:
    """Does a help text say a default itself ("default: X", "default X", "(default ...)")?"""
    return re.search(r"\bdefault\b(?![_(])", text) is not None


class Parser(argparse.ArgumentParser):
    """argparse with usage errors on EX_USAGE (64): exit 2 means "a peer was lost" here."""

    def error(self, message: str) -> Any:  # argparse's signature returns NoReturn
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def command(sub: Any, name: str, help: str, description: str | None = None) -> Parser:
    """A subcommand parser with the shared formatter (``help`` is its line in ``commap -h``).

    It accepts ``-q`` and ``-v`` too, so ``commap run ... -q`` works as ``commap -q run ...``
    (SUPPRESS: absent there, the value given before the command stays)."""
    p: Parser = sub.add_parser(
        name, help=help, description=description or help, formatter_class=Formatter
    )
    add_global_flags(p, argparse.SUPPRESS)
    return p


def add_global_flags(p: argparse.ArgumentParser, default: Any = False) -> None:
    """``-v`` and ``-q``: on ``commap`` itself and, repeated, on every command."""
    p.add_argument(
        "-v", "--verbose", action="store_true", default=default, help="log debug messages"
    )
    p.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        default=default,
        help="no progress or status lines (for scripts)",
    )


def _number(kind: type, what: str, lo: float, open_lo: bool) -> Any:
    def parse(text: str) -> Any:
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if v != v or v in (float("inf"), float("-inf")) or v < lo or (open_lo and v == lo):
            raise argparse.ArgumentTypeError(f"{text!r}: give {what}")
        return v

    parse.__name__ = what  # argparse names the type in its message
    return parse


positive_int = _number(int, "a whole number >= 1", 1, False)
count_int = _number(int, "a whole number >= 0", 0, False)
positive_float = _number(float, "a number > 0", 0.0, True)
seconds_float = _number(float, "a number of seconds >= 0", 0.0, False)


FOXGLOVE_DEFAULT = "127.0.0.1:8765"


def parse_endpoint(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` of a Foxglove live view (a PORT alone is on loopback; ``[::1]:PORT`` for
    IPv6); ValueError naming the fix."""
    host, sep, port = text.rpartition(":")
    host = (host if sep else "").strip("[]") or FOXGLOVE_DEFAULT.split(":")[0]
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(
            f"{text!r}: PORT must be a number 0..65535 (0 = any free port), as in 8765 or "
            "0.0.0.0:8765"
        )
    return host, int(port)


def foxglove_endpoint(text: str) -> str:
    """argparse's check of ``--foxglove [HOST:]PORT`` (a usage error, exit 64, when parsed)."""
    try:
        parse_endpoint(text)
    except ValueError as exn:
        raise argparse.ArgumentTypeError(str(exn)) from None
    return text


foxglove_endpoint.__name__ = "[HOST:]PORT"


def add_foxglove_arg(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument(
        "--foxglove",
        nargs="?",
        const=FOXGLOVE_DEFAULT,
        type=foxglove_endpoint,
        metavar="[HOST:]PORT",
        help=f"serve {what} to Foxglove over its WebSocket protocol (without a value: "
        f"{FOXGLOVE_DEFAULT}; a PORT alone is on loopback; 0 picks a free port)",
    )


def add_scenario_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="realistic", help=SCENARIO_HELP)


def add_mode_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mode", choices=MODES, default="as", help=MODES_HELP)


def add_force_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--force", action="store_true", help="replace output files that already exist")


def check_output(
    path: str | Path | None, force: bool, *, inputs: Iterable[str | Path] = ()
) -> None:
    """Refuse, before any work, an output that exists (unless ``force``), that is one of the
    command's inputs, or whose directory cannot be written; raises :class:`UsageError`."""
    if path is None or str(path) == "":
        return
    p = Path(path)
    for i in inputs:
        if Path(i).exists() and p.exists() and p.resolve() == Path(i).resolve():
            raise UsageError(f"{p} is this command's input; write the output to another path")
    if p.is_dir():
        raise UsageError(f"{p} is a directory; give a file path")
    if p.exists() and not force:
        raise UsageError(f"{p} exists; give another path, or --force to replace it")
    parent = p.parent if str(p.parent) else Path(".")
    existing = next((a for a in (parent, *parent.parents) if a.exists()), Path("."))
    if not existing.is_dir() or not os.access(existing, os.W_OK):
        raise UsageError(f"cannot write {p}: {existing} is not a writable directory")


def check_output_dir(path: str | Path) -> None:
    """A directory that exists or can be created (``render --out``); raises :class:`UsageError`."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UsageError(f"--out {p} is a file, not a directory; give a directory")
    existing = next((a for a in (p, *p.parents) if a.exists()), Path("."))
    if not os.access(existing, os.W_OK):
        raise UsageError(f"cannot write to {p}: {existing} is not writable")


def new_run_id(prefix: str) -> str:
    """``PREFIX-YYYYMMDD-HHMMSS-mmm-xxxxxxxx``: the time to the millisecond and a random suffix, so
    two runs started in the same millisecond still get two ids (and two recordings)."""
    now = time.time()
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
    return f"{prefix}-{stamp}-{int(now * 1000) % 1000:03d}-{secrets.token_hex(4)}"


def suggest(word: str, valid: Iterable[str]) -> str:
    """``": did you mean X?"`` for the nearest valid word, or ``""``."""
    near = difflib.get_close_matches(word, list(valid), n=1, cutoff=0.6)
    return f": did you mean {near[0]}?" if near else ""


def progress(
    it: Iterable[T], total: int | None, unit: str, quiet: bool, desc: str = ""
) -> Iterator[T]:
    """A progress bar on stderr when it is a terminal and not ``--quiet``."""
    if quiet or not sys.stderr.isatty():
        return iter(it)
    from tqdm import tqdm

    return iter(tqdm(it, total=total, unit=unit, file=sys.stderr, desc=desc or None, leave=False))
