"""``commap experiment --cluster``: a real Dask scheduler and two workers on 127.0.0.1.

The same experiment runs with ``--jobs`` and on the cluster and must give the same JSON (but for
the timing and where it ran); then a worker is killed while it holds a simulation, and the run
still ends with the same JSON (the scheduler re-runs that worker's simulations elsewhere).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")  # the `test` extra installs it

pytestmark = [pytest.mark.integration, pytest.mark.slow]
ROOT = Path(__file__).resolve().parent.parent
SIMS = "4"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Cluster:
    def __init__(self) -> None:
        self.address = f"tcp://127.0.0.1:{_free_port()}"
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}

    def start(self, name: str, *args: str) -> None:
        self.procs[name] = subprocess.Popen(
            [sys.executable, "-m", "dask", *args],
            cwd=ROOT,
            env=self.env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )

    def kill(self, name: str) -> None:
        p = self.procs[name]
        if p.poll() is None:
            os.kill(p.pid, signal.SIGKILL)
            p.wait(timeout=10)


@pytest.fixture
def cluster() -> Iterator[Cluster]:
    c = Cluster()
    port = c.address.rsplit(":", 1)[1]
    c.start("scheduler", "scheduler", "--host", "127.0.0.1", "--port", port, "--no-dashboard")
    for name in ("w1", "w2"):
        # no nanny: killing the worker's process loses the worker (a nanny would restart it)
        c.start(
            name, "worker", c.address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
            "--name", name, "--memory-limit", "0",
        )  # fmt: skip
    try:
        with distributed.Client(c.address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        yield c
    finally:
        for name in list(c.procs):
            c.kill(name)


def _experiment(out: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "tools.cli", "experiment", "--scenario", "maze", "--sims", SIMS,
         "--json", str(out), *extra],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )  # fmt: skip


def _result(proc: subprocess.Popen[str], out: Path) -> dict:
    try:
        text, _ = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 0, text
    got = json.loads(out.read_text())
    for where in ("seconds", "jobs", "cluster"):
        got.pop(where, None)
    return got


def test_cluster_gives_the_jobs_results_and_survives_a_lost_worker(
    cluster: Cluster, tmp_path: Path
) -> None:
    local = _result(_experiment(tmp_path / "jobs.json", "--jobs", "2"), tmp_path / "jobs.json")
    remote_out = tmp_path / "cluster.json"
    remote = _result(_experiment(remote_out, "--cluster", cluster.address), remote_out)
    assert remote == local
    assert len(local["rows"]) == int(SIMS)

    # again, and kill w1 as soon as it is working on a simulation
    lost_out = tmp_path / "lost.json"
    proc = _experiment(lost_out, "--cluster", cluster.address)
    killed = False
    with distributed.Client(cluster.address, timeout="60s") as client:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            busy = {w: t for w, t in client.processing().items() if t}
            names = {w: info["name"] for w, info in client.scheduler_info()["workers"].items()}
            if any(names.get(w) == "w1" for w in busy):
                cluster.kill("w1")
                killed = True
                break
            time.sleep(0.05)
    assert killed, "w1 never got a simulation to lose"
    assert _result(proc, lost_out) == local


def test_unreachable_scheduler_is_a_one_line_error(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "tools.cli", "experiment", "--scenario", "maze", "--sims", "1",
         "--cluster", f"tcp://127.0.0.1:{_free_port()}"],
        cwd=ROOT, capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr
    assert "cannot reach the Dask scheduler" in proc.stderr
