"""``commap demo``: the world, the Seeker and the Supporter as three processes on loopback (a
team's scenario: the world and every robot, each its own process; docs/protocol.md §14).

The demo is a small process supervisor (docs/running.md, "The demo"):

- it says at once where the run goes, then shows what its children say as they say it (the
  world's status lines: whom it waits for, who joined, the tick every few seconds; a robot's
  kernels loading on a first run), on stderr; the world's summary goes to stdout at the end;
- a child that fails ends the demo at once: the others get SIGTERM (which every role handles as
  Ctrl-C: the world closes its recording whole and tells the robots), and the demo exits with
  the world's code (1 for a scenario it cannot read), or the robot's if the world's was 0;
- SIGINT and SIGTERM to the demo stop it the same way, and it exits 2, as an interrupted world
  does. The children get SIGTERM, not SIGINT: a demo started as a background job of a script
  inherits an ignored SIGINT, and so do its children;
- every wait is bounded: ``timeout_s`` for the run, :data:`STOP_S` for a stopping child (then
  SIGKILL; the world's recording is then left for ``commap recover``).
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import FrameType
from typing import IO

from protocol.keys import robot
from world.scenario import load_scenario

from .cliutil import new_run_id
from .runtime.net import free_port

STOP_S = 15.0  # a child told to stop (SIGTERM) is given this long before SIGKILL
POLL_S = 0.1
GRACE_S = 5.0  # a robot failed: the world is given this long to end the run itself
EXIT_INTERRUPTED = 2

Echo = Callable[[str], None]


def launch(
    role: str, *args: str, prefix: Sequence[str] = (), quiet: bool = True
) -> subprocess.Popen[str]:
    """A child ``commap ROLE ...``: its stderr (and a robot's stdout) to the demo's reader; the
    world's stdout (the summary) apart."""
    return subprocess.Popen(
        [*prefix, sys.executable, "-m", "tools.cli", *(["--quiet"] if quiet else []), role, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE if role == "world" else subprocess.STDOUT,
        text=True,
    )


class _Lines:
    """A child's output read by a thread: every line kept, and echoed as it comes."""

    def __init__(self, stream: IO[str], echo: Echo | None) -> None:
        self.lines: list[str] = []
        self._echo = echo
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream: IO[str]) -> None:
        for line in stream:
            self.lines.append(line.rstrip("\n"))
            if self._echo is not None:
                self._echo(line.rstrip("\n"))

    def text(self, wait_s: float = 2.0) -> str:
        self.join(wait_s)
        return "\n".join(self.lines)

    def join(self, wait_s: float = 2.0) -> None:
        """Until the child's stream ends (it has exited), at most ``wait_s``: every line it said
        is then echoed before the demo says how it ended."""
        self._thread.join(wait_s)


class _Stop(Exception):
    """SIGINT or SIGTERM reached the demo."""


def _on_signal(signum: int, frame: FrameType | None) -> None:
    for s in (signal.SIGINT, signal.SIGTERM):  # once: the shutdown itself is bounded
        signal.signal(s, signal.SIG_IGN)
    raise _Stop(signal.Signals(signum).name)


def stop(procs: Mapping[str, subprocess.Popen[str]], wait_s: float = STOP_S) -> None:
    """SIGTERM to every child still running, then wait (bounded), then SIGKILL the rest."""
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    give_up = time.monotonic() + wait_s
    for p in procs.values():
        try:
            p.wait(max(0.1, give_up - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def run_demo(
    scenario: str,
    mode: str,
    timeout_s: float,
    run_id: str | None = None,
    prefix: Mapping[str, Sequence[str]] | None = None,
    speculate: bool = True,
    credentials: str | None = None,
    record_dir: str = "runs",
    echo: Echo | None = None,
    pace_s: float = 0.0,
) -> tuple[int, str, dict]:
    """Start the three processes, wait for them (bounded), return (exit code, output, summary).

    ``echo`` gets every line the children say, as they say it (the command line prints them;
    then the children are not quiet). ``prefix`` may put a command before a role's (e.g.
    ``taskset -c 1`` for the benchmark); ``speculate=False`` runs the Supporter with
    ``--no-speculate``; ``credentials`` runs all three in the secure mode (docs/security.md);
    ``pace_s`` is the world's ``--pace``.
    SIGINT or SIGTERM stop the children as Ctrl-C does (exit 2) when this runs in the main
    thread."""
    pre = prefix or {}
    secure = ("--credentials", credentials) if credentials else ()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    run_id = run_id or new_run_id("demo")
    record = f"{record_dir}/{run_id}.mcap"
    quiet = echo is None
    # the scenario first: a bad one is one line (ScenarioError) before anything starts or is said
    scen = load_scenario(scenario)
    if echo is not None:
        echo(f"demo: run {run_id} on {endpoint}, recording to {record}")
    main = threading.current_thread() is threading.main_thread()
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)} if main else {}
    for s in old:
        signal.signal(s, _on_signal)
    procs: dict[str, subprocess.Popen[str]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        summary = Path(tmp) / "summary.json"
        try:
            roles = {
                "world": (
                    "--scenario",
                    scenario,
                    "--mode",
                    mode,
                    "--listen",
                    endpoint,
                    "--run-id",
                    run_id,
                    "--record",
                    record,
                    "--summary",
                    str(summary),
                    *(("--pace", str(pace_s)) if pace_s > 0 else ()),
                    *secure,
                ),
            }
            # every robot of the scenario, by name (seeker/1 in a team: docs/protocol.md §14)
            robots = [("seeker", i) for i in range(len(scen.seekers))]
            if mode != "u":
                robots += [("supporter", j) for j in range(len(scen.routes))]
            command = {"world": "world"}
            for kind, i in robots:
                name = robot(kind, i, scen.team)
                no_spec = () if speculate or kind == "seeker" else ("--no-speculate",)
                roles[name] = ("--connect", endpoint, "--run-id", run_id, *no_spec, *secure)
                roles[name] += ("--index", str(i)) if scen.team else ()
                command[name] = kind
            for role, args in roles.items():
                kind = command[role]
                procs[role] = launch(kind, *args, prefix=pre.get(kind, ()), quiet=quiet)
            said = {r: _Lines(_err(p), echo) for r, p in procs.items()}
            world_out = _Lines(procs["world"].stdout, None)  # type: ignore[arg-type]
            code = _supervise(procs, timeout_s)
        except _Stop as why:
            if echo is not None:
                echo(f"demo: {why}: stopping the world and the robots")
            stop(procs)
            return EXIT_INTERRUPTED, f"demo: stopped by {why}", {}
        finally:
            for s, handler in old.items():
                signal.signal(s, handler)
            stop(procs)
        for lines in said.values():
            lines.join()
        if code is None:
            return 1, f"demo: timed out after {timeout_s:.0f} s", {}
        codes = {role: p.returncode for role, p in procs.items()}
        if any(codes.values()):
            first = next((r for r, c in codes.items() if c == code), "world")
            tail = said[first].text().strip().splitlines()[-3:] if quiet else []
            line = f"demo: the {first} exited {code}; the other processes were stopped"
            return code, "\n".join([*tail, line]), {}
        return 0, world_out.text().strip(), json.loads(summary.read_text())


def _err(p: subprocess.Popen[str]) -> IO[str]:
    stream = p.stderr if p.stderr is not None else p.stdout
    assert stream is not None
    return stream


def _supervise(procs: Mapping[str, subprocess.Popen[str]], timeout_s: float) -> int | None:
    """Wait for the children and return the demo's exit code, or None at the timeout.

    A world that fails ends the demo at once (the robots would wait out their join timeout for
    a hello that will not come): its code. A robot that fails is the world's to notice (it
    does within a tick, and tells the other robot); the world is stopped only if it has not
    ended :data:`GRACE_S` later (a robot that failed before it joined). Then the robot's code,
    unless the world's own is an error."""
    give_up = time.monotonic() + timeout_s
    failed_at: float | None = None
    first: str | None = None
    while time.monotonic() < give_up:
        codes = {r: p.poll() for r, p in procs.items()}
        world = codes["world"]
        if world:
            stop(procs)
            return world
        if first is None:
            first = next((r for r, c in codes.items() if c), None)
            failed_at = time.monotonic() if first is not None else None
        if all(c is not None for c in codes.values()):
            return (codes[first] or 0) if first is not None else 0
        if failed_at is not None and time.monotonic() - failed_at > GRACE_S:
            stop(procs)
            return int(procs[first].returncode) if first is not None else 1
        time.sleep(POLL_S)
    stop(procs)
    return None
