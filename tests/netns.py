"""Hosts made of Linux network namespaces, for the tests that run a world and its robots as if on
separate machines (tests/test_netns.py, tests/test_netns_team.py).

Each host is a namespace with one veth pair to a shared bridge and its own address on a private
10.x subnet; the bridge side of a host's pair is the "cable" a test pulls to cut that host off.
Everything made is removed on exit, also when the test fails. Needs root and iproute2 (CI runs
as root; .ci/deps installs iproute2); without them the test is skipped, saying why.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import pytest


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=20)


@dataclass
class Hosts:
    """The hosts by name: each one's namespace, address and bridge-side interface; and the
    processes started in them (killed by PID when the hosts are removed)."""

    namespaces: dict[str, str]
    addresses: dict[str, str]
    cables: dict[str, str]
    procs: list[subprocess.Popen[str]] = field(default_factory=list)

    def start(self, host: str, cwd: Path, *args: str) -> subprocess.Popen[str]:
        """``commap ARGS`` in ``host``'s namespace, its output piped."""
        p = subprocess.Popen(
            [
                "ip",
                "netns",
                "exec",
                self.namespaces[host],
                sys.executable,
                "-m",
                "tools.cli",
                *args,
            ],
            cwd=cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self.procs.append(p)
        return p

    def cut(self, host: str, seconds: float) -> None:
        """Pull ``host``'s cable for ``seconds``, then plug it back."""
        ip("link", "set", self.cables[host], "down")
        time.sleep(seconds)
        ip("link", "set", self.cables[host], "up")


@contextmanager
def namespaces(prefix: str, subnet: int, names: list[str]) -> Iterator[Hosts]:
    """Hosts ``names`` (short words: they become interface names) on ``10.<subnet>.x.0/24``.
    ``prefix`` (two letters) keeps two tests' interfaces apart; the pid keeps two runs' apart."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("needs root and iproute2 to create network namespaces")
    tag = f"{os.getpid() % 10000}"
    bridge = f"{prefix}br{tag}"
    net = f"10.{subnet}.{os.getpid() % 200}"
    hosts = Hosts(
        {n: f"{prefix}{n}{tag}" for n in names},
        {n: f"{net}.{k + 1}" for k, n in enumerate(names)},
        {n: f"b{n[:4]}{tag}" for n in names},
    )
    _remove(list(hosts.namespaces.values()), bridge)  # a killed earlier run's, of the same pid
    made: list[str] = []
    try:
        ip("link", "add", bridge, "type", "bridge")
        ip("link", "set", bridge, "up")
        for n, ns in hosts.namespaces.items():
            ip("netns", "add", ns)
            made.append(ns)
            veth = f"v{n[:4]}{tag}"
            ip("link", "add", veth, "type", "veth", "peer", "name", hosts.cables[n])
            ip("link", "set", veth, "netns", ns)
            ip("link", "set", hosts.cables[n], "master", bridge)
            ip("link", "set", hosts.cables[n], "up")
            ip("-n", ns, "addr", "add", f"{hosts.addresses[n]}/24", "dev", veth)
            ip("-n", ns, "link", "set", veth, "up")
            ip("-n", ns, "link", "set", "lo", "up")
        yield hosts
    finally:
        for p in hosts.procs:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
        _remove(made, bridge)


def _remove(made: list[str], bridge: str) -> None:
    """Delete the namespaces (their veth pairs go with them) and the bridge; what is not
    there is no error."""
    for ns in made:
        subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=20)
    subprocess.run(["ip", "link", "del", bridge], capture_output=True, timeout=20)


def wait_until_under_way(
    record: Path, world: subprocess.Popen[str], grown: int, timeout_s: float
) -> None:
    """Until the world's recording has grown ``grown`` bytes past its start (header, scenario,
    true map): a few ticks are done. Fails if the world ends or ``timeout_s`` passes first."""
    deadline = time.monotonic() + timeout_s
    start_size = 0
    while not start_size or record.stat().st_size < start_size + grown:
        assert time.monotonic() < deadline and world.poll() is None
        if not start_size and record.exists():
            start_size = record.stat().st_size
        time.sleep(0.1)
