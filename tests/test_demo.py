"""`commap demo` as a newcomer meets it (issue 24, "The first run"): it says what it is doing as
it goes, a world that fails ends it at once, and SIGINT or SIGTERM to its PID stop its children
the way Ctrl-C stops a world (the recording closed whole), exit 2, no child left running."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tools.recording.doctor import diagnose

pytestmark = pytest.mark.integration


def _default_sigint() -> None:
    """What a terminal's shell gives a foreground job: SIGINT at its default (a background job
    of a script, which pytest's workers may be, inherits it ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Demo:
    """`commap demo` started in ``cwd``; its stderr read as it comes."""

    def __init__(self, cwd: Path, *args: str) -> None:
        self.t0 = time.monotonic()
        self.p = subprocess.Popen(
            [sys.executable, "-m", "tools.cli", "demo", "--timeout", "300", *args],
            cwd=cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            preexec_fn=_default_sigint,
        )
        self.err: list[str] = []
        self._new = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.p.stderr is not None
        for line in self.p.stderr:
            with self._new:
                self.err.append(line.rstrip("\n"))
                self._new.notify_all()

    def wait_for(self, pattern: str, timeout: float = 120) -> str:
        """The first stderr line matching ``pattern`` (bounded)."""
        give_up = time.monotonic() + timeout
        with self._new:
            while True:
                hit = next((ln for ln in self.err if re.search(pattern, ln)), None)
                if hit is not None:
                    return hit
                left = give_up - time.monotonic()
                assert left > 0 and self.p.poll() is None, (pattern, self.err)
                self._new.wait(min(left, 1.0))

    def finish(self, timeout: float = 120) -> tuple[int, str, str, float]:
        # not communicate(): it would read stderr too, racing the reader thread for its lines
        assert self.p.stdout is not None
        out = self.p.stdout.read()  # until the demo exits (bounded by the wait below)
        self.p.wait(timeout)
        self._reader.join(10)
        return self.p.returncode, out, "\n".join(self.err), time.monotonic() - self.t0

    def run_id(self) -> str:
        m = re.match(r"demo: run (\S+) on ", self.wait_for(r"^demo: run "))
        assert m is not None
        return m.group(1)


def _running_with(text: str) -> list[int]:
    """PIDs of the processes whose command line contains ``text`` (the run id)."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and d.name != str(os.getpid()):
            try:
                if text.encode() in (d / "cmdline").read_bytes():
                    pids.append(int(d.name))
            except OSError:
                continue
    return pids


@pytest.fixture
def kill_leftovers() -> list[str]:
    """Run ids whose processes are killed (by PID) after the test, whatever happened."""
    runs: list[str] = []
    yield runs
    for run in runs:
        for pid in _running_with(run):
            os.kill(pid, signal.SIGKILL)


def test_the_demo_says_what_it_is_doing(
    scenario: Path, tmp_path: Path, kill_leftovers: list[str]
) -> None:
    """Its first line at once, then the world's and the robots' lines as they come (joined,
    the tick every few seconds), the summary on stdout, a whole recording in ./runs."""
    demo = Demo(tmp_path, "--scenario", str(scenario), "--pace", "0.1")
    run = demo.run_id()
    kill_leftovers.append(run)
    code, out, err, _ = demo.finish()
    assert code == 0, err
    assert err.splitlines()[0].startswith(f"demo: run {run} on tcp/127.0.0.1:")
    for said in (
        rf"^commap world: run {run}: the seeker joined$",
        rf"^commap world: run {run}: the supporter joined$",
        rf"^commap world: run {run}: tick \d+$",  # the run is 8 s at --pace 0.1
        r"^commap seeker: the run ended: reached the goal",
    ):
        assert any(re.search(said, ln) for ln in err.splitlines()), (said, err)
    assert out.startswith(f"run {run}: reached the goal in ")
    assert "Traceback" not in err + out
    d = diagnose(tmp_path / "runs" / f"{run}.mcap")
    assert d.ok and d.aborted is None, d.problems


def test_a_world_that_fails_at_once_ends_the_demo_at_once(
    tmp_path: Path, kill_leftovers: list[str]
) -> None:
    """A misspelt scenario: one line on stderr naming it, exit 1, well before the robots' 60 s
    join timeout (which a demo waiting for its children would wait out), no advice to start a
    world on stdout. The demo reads the scenario itself (to know the team it starts), so the
    line is its own, said before any process starts; the world's would do too."""
    demo = Demo(tmp_path, "--scenario", "realsitic")
    kill_leftovers.append("realsitic")  # every process of this demo names the scenario
    code, out, err, seconds = demo.finish()
    assert code == 1, err
    assert seconds < 40, err
    assert out == ""
    assert any(
        ln.startswith(("commap demo: error: ", "commap world: error: ")) and "realsitic" in ln
        for ln in err.splitlines()
    ), err
    assert "Traceback" not in err and "recording to" not in err  # nothing claimed, nothing made
    assert _running_with(kill_leftovers[0]) == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_to_the_demo_stops_its_children_as_ctrl_c(
    sig: signal.Signals, scenario: Path, tmp_path: Path, kill_leftovers: list[str]
) -> None:
    demo = Demo(tmp_path, "--scenario", str(scenario), "--pace", "0.2")  # a 16 s run
    run = demo.run_id()
    kill_leftovers.append(run)
    demo.wait_for(rf"commap world: run {run}: the supporter joined")
    time.sleep(1.0)  # into the run
    children = _running_with(run)
    assert len(children) == 3, children  # the world, the seeker, the supporter
    demo.p.send_signal(sig)
    code, out, err, _ = demo.finish(timeout=60)
    assert code == 2, err
    assert "Traceback" not in err
    assert f"commap world: stopped by a signal; recording finished at runs/{run}.mcap" in err
    assert _running_with(run) == []
    d = diagnose(tmp_path / "runs" / f"{run}.mcap")
    assert d.ok, d.problems
    assert d.aborted is not None and d.aborted.endswith(": world: stopped by a signal")
