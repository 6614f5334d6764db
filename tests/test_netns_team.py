"""A team across "machines": the world and 2 Seekers + 3 Supporters in six network namespaces.

As tests/test_netns.py does for the pair: the test builds the namespaces (a bridge, a veth pair
per host, its own 10.x addresses), runs the world listening on its own address and every robot
connecting to it, checks the run gives the in-process bytes (also with one Supporter's link cut
for 10 s mid-run), and removes everything even when it fails. Needs root and iproute2.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest

from tools.experiments.inprocess import run_episode
from world.scenario import load_scenario

from .netns import Hosts, namespaces, wait_until_under_way
from .procs import TEAM_SCENARIO

pytestmark = pytest.mark.integration

ROBOTS = [("seeker", 0), ("seeker", 1), ("supporter", 0), ("supporter", 1), ("supporter", 2)]


@pytest.fixture
def six_hosts() -> Iterator[Hosts]:
    with namespaces("ct", 232, ["world", *(f"{r[:2]}{i}" for r, i in ROBOTS)]) as hosts:
        yield hosts


def _run(hosts: Hosts, tmp: Path, cut_s: float = 0.0) -> list[int]:
    scenario = tmp / "team.toml"
    scenario.write_text(TEAM_SCENARIO)
    endpoint = f"tcp/{hosts.addresses['world']}:7447"
    record = tmp / "ns.mcap"
    pace = ("--pace", "0.1") if cut_s else ()
    world = hosts.start(
        "world", tmp, "world", "--scenario", str(scenario), "--listen", endpoint,
        "--run-id", "nst", "--record", str(record), "--summary", str(tmp / "s.json"), *pace,
    )  # fmt: skip
    for r, i in ROBOTS:
        hosts.start(f"{r[:2]}{i}", tmp, r, "--connect", endpoint, "--index", str(i))
    if cut_s:
        wait_until_under_way(record, world, 3000, 180)
        hosts.cut("su1", cut_s)  # supporter 1's link
    outs = [p.communicate(timeout=300)[0] for p in hosts.procs]
    codes = [p.returncode for p in hosts.procs]
    assert codes == [0] * len(hosts.procs), "\n---\n".join(outs)
    return codes


def _same_as_in_process(tmp: Path) -> None:
    got = json.loads((tmp / "s.json").read_text())
    ref = run_episode(load_scenario(tmp / "team.toml"), "as")
    assert got["payloads"] == [p.hex() for p in ref.payloads]
    assert [[tuple(c) for c in s["trail"]] for s in got["seekers"]] == [
        r.trail for r in ref.seekers
    ]


def test_six_namespaces(six_hosts: Hosts, tmp_path: Path) -> None:
    _run(six_hosts, tmp_path)
    _same_as_in_process(tmp_path)


def test_a_supporters_link_down_for_10_s(six_hosts: Hosts, tmp_path: Path) -> None:
    """Under the 60 s peer timeout a team waits for a Supporter whose link is down; the run is
    the unbroken one."""
    _run(six_hosts, tmp_path, cut_s=10.0)
    _same_as_in_process(tmp_path)
