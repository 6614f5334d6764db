"""Three "machines": the world, the Seeker and the Supporter in three network namespaces.

The test builds the namespaces itself (a bridge and three veth pairs, its own 10.x addresses),
runs the world listening on its own address and the robots connecting to it, checks the run
completes with the same result as in-process (also with the Supporter's link cut for 20 s in the
middle of the run), and removes everything even when it fails. Needs root and iproute2 (CI runs
as root; .ci/run installs iproute2).
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tools.experiments.inprocess import run_episode
from world.scenario import load_scenario

from .netns import Hosts, namespaces, wait_until_under_way
from .procs import SMALL_SCENARIO as SCENARIO

pytestmark = pytest.mark.integration


@pytest.fixture
def three_hosts() -> Iterator[Hosts]:
    with namespaces("cm", 231, ["world", "seeker", "supporter"]) as hosts:
        yield hosts


def _run(hosts: Hosts, tmp_path: Path, cut_s: float = 0.0) -> tuple[list[int], list[str], float]:
    """One run across the namespaces; with ``cut_s``, the Supporter's link goes down that long
    once the run is under way. Returns the exit codes, the outputs and the seconds from the link
    coming back to the world's next recorded message (0 without a cut)."""
    scenario = tmp_path / "small.toml"
    scenario.write_text(SCENARIO)
    endpoint = f"tcp/{hosts.addresses['world']}:7447"
    record = tmp_path / "ns.mcap"
    resumed = 0.0
    pace = ("--pace", "0.1") if cut_s else ()
    world = hosts.start(
        "world", tmp_path, "world", "--scenario", str(scenario), "--listen", endpoint,
        "--run-id", "ns", "--record", str(record), "--summary", str(tmp_path / "s.json"), *pace,
    )  # fmt: skip
    seeker = hosts.start("seeker", tmp_path, "seeker", "--connect", endpoint)
    supporter = hosts.start("supporter", tmp_path, "supporter", "--connect", endpoint)
    if cut_s:
        wait_until_under_way(record, world, 1000, 120)
        hosts.cut("supporter", cut_s)
        size = record.stat().st_size
        back = time.monotonic()
        while record.stat().st_size == size and time.monotonic() < back + 60:
            time.sleep(0.05)
        resumed = time.monotonic() - back
    outs = [p.communicate(timeout=180)[0] for p in (world, seeker, supporter)]
    return [p.returncode for p in (world, seeker, supporter)], outs, resumed


def _same_as_in_process(tmp_path: Path) -> None:
    got = json.loads((tmp_path / "s.json").read_text())
    ref = run_episode(load_scenario(tmp_path / "small.toml"), "as")
    assert got["payloads"] == [p.hex() for p in ref.payloads]
    assert [tuple(c) for c in got["trail"]] == ref.trail and got["cost"] == ref.cost
    assert got["reports"]["seeker"]["connections"] >= 1


def test_three_namespaces(three_hosts: Hosts, tmp_path: Path) -> None:
    codes, outs, _ = _run(three_hosts, tmp_path)
    assert codes == [0, 0, 0], outs
    _same_as_in_process(tmp_path)


def test_the_supporters_link_down_for_20_s(three_hosts: Hosts, tmp_path: Path) -> None:
    """Under the 60 s peer timeout a dead link is waited for; the run is the unbroken one."""
    codes, outs, resumed = _run(three_hosts, tmp_path, cut_s=20.0)
    assert codes == [0, 0, 0], outs
    _same_as_in_process(tmp_path)
    assert resumed < 60
