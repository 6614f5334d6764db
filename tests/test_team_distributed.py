"""A team as real processes over Zenoh on loopback: 2 Seekers and 3 Supporters, six processes
with the world, give the in-process bytes; robots that answer wrongly are refused in one line."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from tools.experiments.inprocess import run_episode
from tools.recording.model import open_recording
from tools.recording.team import verify
from tools.runtime.net import free_port
from world.scenario import load_scenario

from .procs import TEAM_SCENARIO, Procs, start_world

pytestmark = pytest.mark.integration
ROBOTS = [("seeker", 0), ("seeker", 1), ("supporter", 0), ("supporter", 1), ("supporter", 2)]


@pytest.fixture
def team(tmp_path: Path) -> Path:
    p = tmp_path / "team.toml"
    p.write_text(TEAM_SCENARIO)
    return p


def _world(procs: Procs, scenario: Path, endpoint: str, tmp: Path, *extra: str) -> None:
    start_world(procs, "t2", scenario, endpoint, tmp, *extra)


def test_six_processes_equal_one(procs: Procs, team: Path, tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    # in any order: two robots before the world, the others after it
    for role, i in ROBOTS[3:]:
        procs.start(f"{role}/{i}", role, "--connect", endpoint, "--index", str(i))
    time.sleep(0.5)
    _world(procs, team, endpoint, tmp_path)
    for role, i in ROBOTS[:3]:
        procs.start(f"{role}/{i}", role, "--connect", endpoint, "--index", str(i))
    outs = {}
    for name in ["world", *(f"{r}/{i}" for r, i in ROBOTS)]:
        code, outs[name] = procs.wait(name, timeout=300)
        assert code == 0, f"{name}: {outs[name]}"
    for r, i in ROBOTS:
        assert f"the {r}/{i} joined" in outs["world"]
        assert f"commap {r}: joined run t2 (mode AS)" in outs[f"{r}/{i}"]
    got = json.loads((tmp_path / "summary.json").read_text())
    ref = run_episode(load_scenario(team), "as")
    assert got["payloads"] == [p.hex() for p in ref.payloads]
    assert got["thetas"] == ref.thetas and got["cost"] == ref.cost
    assert [[tuple(c) for c in s["trail"]] for s in got["seekers"]] == [
        r.trail for r in ref.seekers
    ]
    for (j, i), link in ref.links.items():
        mine = got["links"][f"supporter/{j}->seeker/{i}"]
        assert mine["paper_bits"] == link.paper_bits and mine["thetas"] == link.thetas
    assert set(got["reports"]) == {f"{r}/{i}" for r, i in ROBOTS}
    with open(tmp_path / "run.mcap", "rb") as fh:
        reader = make_reader(fh)
        topics = [c.topic for _, c, _ in reader.iter_messages()]
    for (j, i), link in ref.links.items():
        key = f"commap/t2/abstraction/supporter/{j}/seeker/{i}"
        assert topics.count(key) == link.messages, key
    for i, r in enumerate(ref.seekers):
        assert topics.count(f"commap/t2/move/seeker/{i}") == r.steps
    assert topics.count("commap/t2/sense/supporter/2") == len(load_scenario(team).routes[2])
    _tools_read_the_team(tmp_path / "run.mcap", ref)


def _tools_read_the_team(path: Path, ref: Any) -> None:
    """info accounts every link as the run did; doctor finds nothing; replay --verify
    reproduces every robot's bytes, and finds a changed one."""
    out = subprocess.run(
        [sys.executable, "-m", "tools.cli", "info", str(path), "--json"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    for (j, i), link in ref.links.items():
        mine = doc["links"][f"supporter/{j}->seeker/{i}"]
        assert (mine["paper_bits"], mine["abstractions"]) == (link.paper_bits, link.messages)
    assert doc["summary_agrees"] is True and doc["paper_bits"] == ref.paper_bits
    for cmd in (["doctor", str(path)], ["replay", "--verify", str(path)]):
        out = subprocess.run(
            [sys.executable, "-m", "tools.cli", *cmd],
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )
        assert out.returncode == 0, out.stdout + out.stderr
    png = path.with_suffix(".png")
    out = subprocess.run(
        [sys.executable, "-m", "tools.cli", "render", str(path), "--out", str(png), "--tick", "5"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )  # one panel for the truth, one per Seeker
    assert out.returncode == 0 and png.stat().st_size > 0, out.stderr
    out = subprocess.run(
        [sys.executable, "-m", "tools.cli", "cat", str(path)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )  # not yet for a team: refused in one line, naming the tools that read one
    assert out.returncode == 1 and len(out.stderr.splitlines()) == 1, out.stderr
    assert "a team's recording" in out.stderr and "Traceback" not in out.stderr
    rec = open_recording(path)
    assert verify(rec).messages == sum(r.steps for r in ref.seekers) + ref.messages + sum(
        1
        for t in range(ref.steps)
        for i, r in enumerate(ref.seekers)
        if t < r.steps and rec.config.helpers(t)
    )
    k = next(
        n for n, m in enumerate(rec.messages) if m.suffix == "abstraction/supporter/1/seeker/0"
    )
    rec.messages[k] = dataclasses.replace(
        rec.messages[k], data=bytes([rec.messages[k].data[0] ^ 0x80]) + rec.messages[k].data[1:]
    )
    assert verify(rec).divergence is not None


def test_two_robots_answering_as_one_are_refused(procs: Procs, team: Path, tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, team, endpoint, tmp_path, "--join-timeout", "20")
    twin = ("seeker", "--connect", endpoint, "--index", "1", "--peer-timeout", "5")
    procs.start("a", *twin)
    time.sleep(3.0)  # the first has answered (and is alive, or setting up) when its twin comes
    procs.start("b", *twin)
    code, out = procs.wait("world", timeout=120)
    assert code == 1, out
    lines = [x for x in out.splitlines() if "answered as seeker/1" in x]
    assert len(lines) == 1 and "Traceback" not in out, out


def test_an_index_the_world_does_not_expect(procs: Procs, team: Path, tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, team, endpoint, tmp_path, "--join-timeout", "20")
    time.sleep(3.0)  # the world listens: the stray reaches it, and no hello is for it
    procs.start("stray", "supporter", "--connect", endpoint, "--index", "7", "--join-timeout", "5")
    code, out = procs.wait("stray", timeout=60)
    assert code == 1 and "has a supporter 7" in out and "Traceback" not in out, out
    code, out = procs.wait("world", timeout=60)
    assert code == 1 and "did not join" in out, out
    procs.start("bad", "seeker", "--connect", endpoint, "--index", "99")
    code, out = procs.wait("bad", timeout=60)
    assert code == 64 and "--index" in out, out


def test_each_robot_of_a_team_holds_only_its_own_keys() -> None:
    from tools.runtime.credentials import access_control

    acl = access_control(2, 3)
    by = {
        r["id"].rsplit("-", 1)[0]: r["key_exprs"]
        for r in acl["rules"]
        if r["flows"] == ["ingress"] and r["messages"] == ["put"]
    }
    assert by["supporter-1"] == [
        "commap/*/abstraction/supporter/1/seeker/0",
        "commap/*/abstraction/supporter/1/seeker/1",
        "commap/*/abort",
        "commap/*/report/supporter/1",
    ]
    senses = {
        r["id"].rsplit("-", 1)[0]: [k for k in r["key_exprs"] if "/sense/" in k]
        for r in acl["rules"]
        if r["flows"] == ["egress"] and r["messages"] == ["put"]
    }
    assert senses["seeker-1"] == ["commap/*/sense/seeker/1"]  # each window to its robot only
    assert senses["supporter"] == ["commap/*/sense/supporter/0"]
    assert {s["id"]: s["cert_common_names"] for s in acl["subjects"]}["supporter-2"] == [
        "commap-supporter-2"
    ]


def test_a_secure_team_and_a_certificate_for_another_index(
    procs: Procs, team: Path, tmp_path: Path
) -> None:
    from tools.demo import run_demo
    from tools.runtime.credentials import create

    creds = tmp_path / "creds"
    names = {p.name for p in create(creds, ["localhost", "127.0.0.1"], 2, 3)}
    assert {"seeker-1.pem", "supporter-2.key", "supporter.pem"} <= names
    code, text, summary = run_demo(
        str(team), "as", 600, credentials=str(creds), record_dir=str(tmp_path)
    )
    assert code == 0, text
    ref = run_episode(load_scenario(team), "as")
    assert summary["payloads"] == [p.hex() for p in ref.payloads]
    # supporter 1 holding supporter 0's certificate: the router lets it answer no hello of its
    # own index, so it never joins; the world names the robot missing
    stolen = tmp_path / "stolen"
    stolen.mkdir()
    for n in ("ca.pem", "world.pem", "world.key"):
        (stolen / n).write_bytes((creds / n).read_bytes())
    for role, i in ROBOTS:
        s = role if i == 0 else f"{role}-{i}"
        src = "supporter" if s == "supporter-1" else s
        for e in ("pem", "key"):
            (stolen / f"{s}.{e}").write_bytes((creds / f"{src}.{e}").read_bytes())
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(
        procs,
        team,
        endpoint,
        tmp_path,
        "--join-timeout",
        "15",
        "--credentials",
        str(stolen),
        "--force",
    )
    for role, i in ROBOTS:
        procs.start(
            f"{role}/{i}",
            role,
            "--connect",
            endpoint,
            "--index",
            str(i),
            "--credentials",
            str(stolen),
            "--join-timeout",
            "15",
        )
    code, out = procs.wait("world", timeout=120)
    assert code == 1 and "supporter/1 did not join" in out and "Traceback" not in out, out
    code, out = procs.wait("supporter/1", timeout=120)
    assert code == 1 and "no world said hello" in out, out
