"""Three "machines": the world, the Seeker and the Supporter in three network namespaces.

The test builds the namespaces itself (a bridge and three veth pairs, its own 10.x addresses),
runs the world listening on its own address and the robots connecting to it, checks the run
completes with the same result as in-process (also with the Supporter's link cut for 20 s in the
middle of the run), and removes everything even when it fails. Needs root and iproute2 (CI runs
as root; .ci/run installs iproute2).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tools.experiments.inprocess import run_episode
from world.scenario import load_scenario

from .procs import SMALL_SCENARIO as SCENARIO

pytestmark = pytest.mark.integration

SUBNET = "10.231.{}"


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=20)


@pytest.fixture
def three_hosts() -> Iterator[dict[str, tuple[str, str]]]:
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("needs root and iproute2 to create network namespaces")
    tag = f"{os.getpid() % 10000}"
    bridge = f"cmbr{tag}"
    hosts = {
        role: (f"cm{role[:2]}{tag}", f"{SUBNET.format(os.getpid() % 200)}.{i + 1}")
        for i, role in enumerate(("world", "seeker", "supporter"))
    }
    made: list[str] = []
    try:
        _ip("link", "add", bridge, "type", "bridge")
        _ip("link", "set", bridge, "up")
        for role, (ns, addr) in hosts.items():
            _ip("netns", "add", ns)
            made.append(ns)
            veth, peer = f"v{role[:2]}{tag}", f"b{role[:2]}{tag}"
            _ip("link", "add", veth, "type", "veth", "peer", "name", peer)
            _ip("link", "set", veth, "netns", ns)
            _ip("link", "set", peer, "master", bridge)
            _ip("link", "set", peer, "up")
            _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", veth)
            _ip("-n", ns, "link", "set", veth, "up")
            _ip("-n", ns, "link", "set", "lo", "up")
        yield {**hosts, "bridge-port": (tag, "")}
    finally:
        for ns in made:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=20)
        subprocess.run(["ip", "link", "del", bridge], capture_output=True, timeout=20)


def _run(
    hosts: dict[str, tuple[str, str]], tmp_path: Path, cut_s: float = 0.0
) -> tuple[list[int], list[str], float]:
    """One run across the namespaces; with ``cut_s``, the Supporter's link goes down that long
    once the run is under way. Returns the exit codes, the outputs and the seconds from the link
    coming back to the world's next recorded message (0 without a cut)."""
    scenario = tmp_path / "small.toml"
    scenario.write_text(SCENARIO)
    world_ns, world_addr = hosts["world"]
    endpoint = f"tcp/{world_addr}:7447"
    cli = [sys.executable, "-m", "tools.cli"]
    procs: list[subprocess.Popen[str]] = []
    record = tmp_path / "ns.mcap"
    resumed = 0.0
    try:

        def start(role: str, *args: str) -> subprocess.Popen[str]:
            ns = hosts[role][0]
            p = subprocess.Popen(
                ["ip", "netns", "exec", ns, *cli, role, *args],
                cwd=tmp_path,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
            procs.append(p)
            return p

        pace = ("--pace", "0.1") if cut_s else ()
        world = start(
            "world",
            "--scenario",
            str(scenario),
            "--listen",
            endpoint,
            "--run-id",
            "ns",
            "--record",
            str(record),
            "--summary",
            str(tmp_path / "s.json"),
            *pace,
        )
        seeker = start("seeker", "--connect", endpoint)
        supporter = start("supporter", "--connect", endpoint)
        if cut_s:
            port = f"bsu{hosts['bridge-port'][0]}"
            deadline = time.monotonic() + 120
            start_size = 0  # the recording's size once it exists (header, scenario, true map)
            while not start_size or record.stat().st_size < start_size + 1000:  # a few ticks in
                assert time.monotonic() < deadline and world.poll() is None
                if not start_size and record.exists():
                    start_size = record.stat().st_size
                time.sleep(0.1)
            _ip("link", "set", port, "down")
            time.sleep(cut_s)
            size = record.stat().st_size
            _ip("link", "set", port, "up")
            back = time.monotonic()
            while record.stat().st_size == size and time.monotonic() < back + 60:
                time.sleep(0.05)
            resumed = time.monotonic() - back
        outs = [p.communicate(timeout=180)[0] for p in (world, seeker, supporter)]
        return [p.returncode for p in (world, seeker, supporter)], outs, resumed
    finally:
        for p in procs:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


def _same_as_in_process(tmp_path: Path) -> None:
    got = json.loads((tmp_path / "s.json").read_text())
    ref = run_episode(load_scenario(tmp_path / "small.toml"), "as")
    assert got["payloads"] == [p.hex() for p in ref.payloads]
    assert [tuple(c) for c in got["trail"]] == ref.trail and got["cost"] == ref.cost
    assert got["reports"]["seeker"]["connections"] >= 1


def test_three_namespaces(three_hosts: dict[str, tuple[str, str]], tmp_path: Path) -> None:
    codes, outs, _ = _run(three_hosts, tmp_path)
    assert codes == [0, 0, 0], outs
    _same_as_in_process(tmp_path)


def test_the_supporters_link_down_for_20_s(
    three_hosts: dict[str, tuple[str, str]], tmp_path: Path
) -> None:
    """Under the 60 s peer timeout a dead link is waited for; the run is the unbroken one."""
    codes, outs, resumed = _run(three_hosts, tmp_path, cut_s=20.0)
    assert codes == [0, 0, 0], outs
    _same_as_in_process(tmp_path)
    assert resumed < 60
