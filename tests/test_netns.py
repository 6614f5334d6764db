"""Three "machines": the world, the Seeker and the Supporter in three network namespaces.

The test builds the namespaces itself (a bridge and three veth pairs, its own 10.x addresses),
runs the world listening on its own address and the robots connecting to it, checks the run
completes with the same result as in-process, and removes everything even when it fails. Needs
root and iproute2 (CI runs as root; .ci/run installs iproute2).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from tools.inprocess import run_episode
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
        yield hosts
    finally:
        for ns in made:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=20)
        subprocess.run(["ip", "link", "del", bridge], capture_output=True, timeout=20)


def test_three_namespaces(three_hosts: dict[str, tuple[str, str]], tmp_path: Path) -> None:
    scenario = tmp_path / "small.toml"
    scenario.write_text(SCENARIO)
    world_ns, world_addr = three_hosts["world"]
    endpoint = f"tcp/{world_addr}:7447"
    cli = [sys.executable, "-m", "tools.cli"]
    procs: list[subprocess.Popen[str]] = []
    try:

        def start(role: str, *args: str) -> subprocess.Popen[str]:
            ns = three_hosts[role][0]
            p = subprocess.Popen(
                ["ip", "netns", "exec", ns, *cli, role, *args],
                cwd=tmp_path,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
            procs.append(p)
            return p

        world = start(
            "world",
            "--scenario",
            str(scenario),
            "--listen",
            endpoint,
            "--run-id",
            "ns",
            "--record",
            str(tmp_path / "ns.mcap"),
            "--summary",
            str(tmp_path / "s.json"),
        )
        seeker = start("seeker", "--connect", endpoint)
        supporter = start("supporter", "--connect", endpoint)
        outs = [p.communicate(timeout=180)[0] for p in (world, seeker, supporter)]
        assert [p.returncode for p in (world, seeker, supporter)] == [0, 0, 0], outs
    finally:
        for p in procs:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
    got = json.loads((tmp_path / "s.json").read_text())
    ref = run_episode(load_scenario(scenario), "as")
    assert got["payloads"] == [p.hex() for p in ref.payloads]
    assert [tuple(c) for c in got["trail"]] == ref.trail and got["cost"] == ref.cost
    assert got["reports"]["seeker"]["connections"] >= 1
