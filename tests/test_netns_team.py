"""A team across "machines": the world and 2 Seekers + 3 Supporters in six network namespaces.

As tests/test_netns.py does for the pair: the test builds the namespaces (a bridge, a veth pair
per host, its own 10.x addresses), runs the world listening on its own address and every robot
connecting to it, checks the run gives the in-process bytes (also with one Supporter's link cut
for 10 s mid-run), and removes everything even when it fails. Needs root and iproute2.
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

from .procs import TEAM_SCENARIO

pytestmark = pytest.mark.integration

SUBNET = "10.232.{}"
ROBOTS = [("seeker", 0), ("seeker", 1), ("supporter", 0), ("supporter", 1), ("supporter", 2)]


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=20)


@pytest.fixture
def six_hosts() -> Iterator[dict[str, tuple[str, str]]]:
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("needs root and iproute2 to create network namespaces")
    tag = f"{os.getpid() % 10000}"
    bridge = f"ctbr{tag}"
    names = ["world", *(f"{r[:2]}{i}" for r, i in ROBOTS)]
    hosts = {
        n: (f"ct{n}{tag}", f"{SUBNET.format(os.getpid() % 200)}.{k + 1}")
        for k, n in enumerate(names)
    }
    made: list[str] = []
    try:
        _ip("link", "add", bridge, "type", "bridge")
        _ip("link", "set", bridge, "up")
        for n, (ns, addr) in hosts.items():
            _ip("netns", "add", ns)
            made.append(ns)
            veth, peer = f"v{n[:4]}{tag}", f"b{n[:4]}{tag}"
            _ip("link", "add", veth, "type", "veth", "peer", "name", peer)
            _ip("link", "set", veth, "netns", ns)
            _ip("link", "set", peer, "master", bridge)
            _ip("link", "set", peer, "up")
            _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", veth)
            _ip("-n", ns, "link", "set", veth, "up")
            _ip("-n", ns, "link", "set", "lo", "up")
        yield {**hosts, "tag": (tag, "")}
    finally:
        for ns in made:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=20)
        subprocess.run(["ip", "link", "del", bridge], capture_output=True, timeout=20)


def _run(hosts: dict[str, tuple[str, str]], tmp: Path, cut_s: float = 0.0) -> list[int]:
    scenario = tmp / "team.toml"
    scenario.write_text(TEAM_SCENARIO)
    endpoint = f"tcp/{hosts['world'][1]}:7447"
    cli = [sys.executable, "-m", "tools.cli"]
    procs: list[subprocess.Popen[str]] = []
    record = tmp / "ns.mcap"
    try:

        def start(host: str, *args: str) -> subprocess.Popen[str]:
            p = subprocess.Popen(
                ["ip", "netns", "exec", hosts[host][0], *cli, *args],
                cwd=tmp,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
            procs.append(p)
            return p

        pace = ("--pace", "0.1") if cut_s else ()
        world = start(
            "world",
            "world",
            "--scenario",
            str(scenario),
            "--listen",
            endpoint,
            "--run-id",
            "nst",
            "--record",
            str(record),
            "--summary",
            str(tmp / "s.json"),
            *pace,
        )
        for r, i in ROBOTS:
            start(f"{r[:2]}{i}", r, "--connect", endpoint, "--index", str(i))
        if cut_s:
            port = f"bsu1{hosts['tag'][0]}"  # supporter 1's side of the bridge
            deadline = time.monotonic() + 180
            start_size = 0  # the recording's size once it exists (header, scenario, true map)
            while not start_size or record.stat().st_size < start_size + 3000:  # a few ticks in
                assert time.monotonic() < deadline and world.poll() is None
                if not start_size and record.exists():
                    start_size = record.stat().st_size
                time.sleep(0.1)
            _ip("link", "set", port, "down")
            time.sleep(cut_s)
            _ip("link", "set", port, "up")
        outs = [p.communicate(timeout=300)[0] for p in procs]
        codes = [p.returncode for p in procs]
        assert codes == [0] * len(procs), "\n---\n".join(outs)
        return codes
    finally:
        for p in procs:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


def _same_as_in_process(tmp: Path) -> None:
    got = json.loads((tmp / "s.json").read_text())
    ref = run_episode(load_scenario(tmp / "team.toml"), "as")
    assert got["payloads"] == [p.hex() for p in ref.payloads]
    assert [[tuple(c) for c in s["trail"]] for s in got["seekers"]] == [
        r.trail for r in ref.seekers
    ]


def test_six_namespaces(six_hosts: dict[str, tuple[str, str]], tmp_path: Path) -> None:
    _run(six_hosts, tmp_path)
    _same_as_in_process(tmp_path)


def test_a_supporters_link_down_for_10_s(
    six_hosts: dict[str, tuple[str, str]], tmp_path: Path
) -> None:
    """Under the 60 s peer timeout a team waits for a Supporter whose link is down; the run is
    the unbroken one."""
    _run(six_hosts, tmp_path, cut_s=10.0)
    _same_as_in_process(tmp_path)
