"""Processes started by the integration tests, killed by PID whatever happens."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

# a small maze run (81 ticks, 16 of them with the Supporter) that the integration tests share
SMALL_SCENARIO = (Path(__file__).parent / "data" / "small-maze.toml").read_text()

# a team on the small maze: 2 Seekers, 3 Supporters (the third's route ends early)
TEAM_SCENARIO = """
name = "small-team"
max_steps = 300
[map]
generator = "maze"
size = 21
seed = 3
[[seeker]]
start = [1, 1]
goal = [19, 19]
window = 3
[[seeker]]
start = [19, 1]
goal = [1, 19]
window = 3
[[supporter]]
start = [5, 10]
route = "DDDDDDDDRRRRRRRR"
window = 7
[[supporter]]
start = [15, 3]
route = "RRRRRRRRRRRRUUUU"
window = 7
[[supporter]]
start = [3, 3]
route = "RRRRRRRR"
window = 7
[encoder]
sigma = 3.33
lambda0 = 0.001
"""


class Procs:
    """Processes started by a test; all killed by PID at the end, whatever happens."""

    def __init__(self, cwd: Path) -> None:
        self.cwd = cwd
        self.procs: dict[str, subprocess.Popen[str]] = {}

    def start(self, name: str, *args: str, **popen: Any) -> subprocess.Popen[str]:
        """``popen`` may replace the output (``stdout=`` a file the test reads as it goes)."""
        p = subprocess.Popen(
            [sys.executable, "-m", "tools.cli", *args],
            cwd=self.cwd,
            **{"stdout": subprocess.PIPE, "stderr": subprocess.STDOUT, "text": True, **popen},
        )
        self.procs[name] = p
        return p

    def wait(self, name: str, timeout: float = 120) -> tuple[int, str]:
        out, _ = self.procs[name].communicate(timeout=timeout)
        return self.procs[name].returncode, out

    def kill_all(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                os.kill(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


def start_two_worlds(procs: Procs, scenario: Path, *extra: str) -> str:
    """Runs ``w1`` and ``w2`` of ``scenario`` on one router (``w2``'s world connects to
    ``w1``'s), unrecorded; returns ``w1``'s endpoint, where robots connect. ``extra`` goes to
    both worlds (their timeouts)."""
    from tools.runtime.net import free_port

    a, b = f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}"
    for run, listen, more in (("w1", a, ()), ("w2", b, ("--connect", a))):
        procs.start(
            run, "world", "--scenario", str(scenario), "--listen", listen, "--run-id", run,
            "--record", "", *extra, *more,
        )  # fmt: skip
    return a


def start_world(
    procs: Procs, run: str, scenario: Path, endpoint: str, tmp: Path, *extra: str, **popen: Any
) -> None:
    """The world of run ``run`` as process ``world``, listening on ``endpoint``, recording to
    ``tmp/run.mcap`` with its summary in ``tmp/summary.json``; ``extra`` are more flags (a
    leading ``-q`` is the command line's, before the command)."""
    quiet = ("-q",) if extra[:1] == ("-q",) else ()
    procs.start(
        "world", *quiet, "world", "--scenario", str(scenario), "--listen", endpoint,
        "--run-id", run, "--record", str(tmp / "run.mcap"), "--summary", str(tmp / "summary.json"),
        *extra[len(quiet):], **popen,
    )  # fmt: skip
