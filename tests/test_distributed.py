"""The three real processes over Zenoh on loopback: results, start order, faults, recording."""

from __future__ import annotations

import json
import os
import shutil
import signal
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tools.experiments.inprocess import run_episode
from tools.recording.grouping import ticks
from tools.recording.model import open_recording
from tools.runtime.net import free_port
from world.scenario import load_scenario

from .procs import Procs, start_world

pytestmark = pytest.mark.integration


def _world(procs: Procs, scenario: Path, endpoint: str, tmp: Path, *extra: str) -> None:
    start_world(procs, "t1", scenario, endpoint, tmp, *extra)


def _robots(procs: Procs, endpoint: str) -> None:
    procs.start("seeker", "seeker", "--connect", endpoint)
    procs.start("supporter", "supporter", "--connect", endpoint)


def test_distributed_equals_in_process(procs: Procs, scenario: Path, tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _robots(procs, endpoint)  # robots first: start order does not matter
    time.sleep(0.5)
    _world(procs, scenario, endpoint, tmp_path)
    outs = {}
    for name in ("world", "seeker", "supporter"):
        code, outs[name] = procs.wait(name)
        assert code == 0, f"{name}: {outs[name]}"
    # each process says what it does: where the world listens, whom it waits for, who joined
    assert f"listening on {endpoint}" in outs["world"]
    assert "waiting for the seeker and the supporter" in outs["world"]
    assert "the seeker joined" in outs["world"] and "the supporter joined" in outs["world"]
    for robot in ("seeker", "supporter"):
        assert f"commap {robot}: joined run t1 (mode AS)" in outs[robot], outs[robot]
        assert f"commap {robot}: the run ended: reached the goal in" in outs[robot]
    got = json.loads((tmp_path / "summary.json").read_text())
    ref = run_episode(load_scenario(scenario), "as")
    assert got["thetas"] == ref.thetas
    assert got["payloads"] == [p.hex() for p in ref.payloads]
    assert [tuple(c) for c in got["trail"]] == ref.trail
    assert got["cost"] == ref.cost and got["payload_bytes"] == ref.payload_bytes
    assert set(got["reports"]) == {"seeker", "supporter"}
    if shutil.which("ss"):  # iproute2; .ci/deps installs it
        assert got["reports"]["seeker"]["bytes_sent"] > ref.path_bytes  # real bytes include framing
    with open(tmp_path / "run.mcap", "rb") as fh:
        reader = make_reader(fh)
        topics = [c.topic for _, c, _ in reader.iter_messages()]
        assert topics.count("commap/t1/abstraction") == len(ref.payloads)
        assert topics.count("commap/t1/move") == ref.steps
        encodings = {c.topic: c.message_encoding for c in reader.get_summary().channels.values()}
    assert encodings["commap/t1/path"] == "x-commap-bits/1"
    assert encodings["commap/t1/move"] == "msgpack"
    # the world sends the Supporter's Sense of tick t+1 once tick t's abstraction is in, never
    # one of a tick that does not come; the recording still groups every message by its tick
    kinds = [t.removeprefix("commap/t1/") for t in topics]
    assert kinds.count("sense/supporter") == len(ref.payloads)
    ahead = [
        i for i, k in enumerate(kinds) if k == "sense/supporter" and kinds[i - 1] == "abstraction"
    ]
    assert ahead, "no Supporter Sense went out ahead of its tick"
    run = ticks(open_recording(tmp_path / "run.mcap"))
    assert len(run.ticks) == ref.steps and run.end is not None
    assert all(
        t.supporter is not None and t.supporter.tick == t.tick
        for t in run.ticks[: len(ref.payloads)]
    )


def test_missing_robot_is_named(procs: Procs, scenario: Path, tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, scenario, endpoint, tmp_path, "--join-timeout", "2")
    procs.start("seeker", "seeker", "--connect", endpoint)
    code, out = procs.wait("world", 60)
    assert code == 1
    assert "supporter did not join" in out and "commap supporter --connect" in out


def wait_for_moves(endpoint: str, run: str, n: int, timeout: float = 60.0) -> None:
    """Block until ``n`` Move messages of ``run`` have been seen on the network (bounded)."""
    import threading

    import zenoh

    from tools.runtime.net import connect_client, zenoh_config

    class Args:
        config = None
        connect = endpoint

    seen = [0]
    done = threading.Event()

    def on_move(_: zenoh.Sample) -> None:
        seen[0] += 1
        if seen[0] >= n:
            done.set()

    conf = zenoh_config(Args(), router=False)  # type: ignore[arg-type]
    with connect_client(conf, "test", endpoint, 30) as s:
        sub = s.declare_subscriber(f"commap/{run}/move", on_move)
        ok = done.wait(timeout)
        sub.undeclare()
    assert ok, f"only {seen[0]} moves of run {run} within {timeout} s"


def _messages(path: Path) -> list[str]:
    with open(path, "rb") as fh:
        return [c.topic for _, c, _ in make_reader(fh).iter_messages()]


def test_kill_a_robot_mid_run(procs: Procs, scenario: Path, tmp_path: Path) -> None:
    """A robot gone is waited for (it may be back) up to --peer-timeout, then named."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, scenario, endpoint, tmp_path, "--pace", "0.1", "--peer-timeout", "3")
    _robots(procs, endpoint)
    wait_for_moves(endpoint, "t1", 10)  # well into the run
    assert procs.procs["supporter"].poll() is None
    os.kill(procs.procs["supporter"].pid, signal.SIGKILL)
    t0 = time.monotonic()
    world_code, world_out = procs.wait("world", 30)
    seeker_code, seeker_out = procs.wait("seeker", 30)
    assert 3.0 <= time.monotonic() - t0 < 10.0
    assert world_code == 2, world_out
    assert "peer lost: the supporter was gone for 3 s" in world_out, world_out
    assert "--peer-timeout 3 s" in world_out and "Traceback" not in world_out
    assert seeker_code == 2, seeker_out
    assert "run aborted: world: the supporter was gone" in seeker_out
    topics = _messages(tmp_path / "run.mcap")  # finished by the world: indexed, readable
    assert topics.count("commap/t1/move") >= 10


def test_sigterm_on_the_world(procs: Procs, scenario: Path, tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, scenario, endpoint, tmp_path, "--pace", "0.1")
    _robots(procs, endpoint)
    wait_for_moves(endpoint, "t1", 10)
    os.kill(procs.procs["world"].pid, signal.SIGTERM)
    assert procs.wait("world", 30)[0] == 2
    assert procs.wait("seeker", 30)[0] == 2
    assert procs.wait("supporter", 30)[0] == 2
    with open(tmp_path / "run.mcap", "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics.message_count > 10


def test_malformed_bytes_abort_the_run(procs: Procs, scenario: Path, tmp_path: Path) -> None:
    import zenoh

    from tools.runtime.net import zenoh_config

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, scenario, endpoint, tmp_path, "--pace", "0.1")
    _robots(procs, endpoint)
    wait_for_moves(endpoint, "t1", 3)

    class Args:
        config = None
        connect = endpoint

    with zenoh.open(zenoh_config(Args(), router=False)) as s:  # type: ignore[arg-type]
        s.put("commap/t1/move", b"\xc1garbage")
        time.sleep(0.5)
    code, out = procs.wait("world", 30)
    assert code == 1, out
    assert "commap/t1/move" in out and "tick" in out and "Traceback" not in out
    assert procs.wait("seeker", 30)[0] in (1, 2)
    assert procs.wait("supporter", 30)[0] in (1, 2)
    assert _messages(tmp_path / "run.mcap").count("commap/t1/move") >= 1
    # the stranger's bytes cost nothing of the recording: the tools read it and report them
    import subprocess
    import sys

    for cmd in (["info"], ["cat"], ["render", "--out", str(tmp_path / "frames")]):
        p = subprocess.run(
            [sys.executable, "-m", "tools.cli", cmd[0], str(tmp_path / "run.mcap"), *cmd[1:]],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert p.returncode == 3, p.stderr  # read, with problems
        (note,) = [ln for ln in p.stderr.splitlines() if "problem:" in ln]
        assert note.startswith(f"commap {cmd[0]}: problem: {tmp_path / 'run.mcap'}: message #")
        assert " on commap/t1/move, tick " in note
        assert note.endswith(": undecodable bytes: not a msgpack message: ; left out")
        if cmd[0] == "cat":
            faults = [json.loads(ln) for ln in p.stdout.splitlines() if '"fault"' in ln]
            assert [f["fields"]["hex"] for f in faults] == [b"\xc1garbage".hex()]


def test_two_runs_share_one_network(procs: Procs, scenario: Path, tmp_path: Path) -> None:
    """World B joins world A's router; both runs' robots connect to A; run ids keep them apart.

    B's run is paced to be the longer one: A's run ends first, and A keeps routing B's robots
    until B's run has ended too."""
    a, b = f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}"
    for run, listen, extra in (("ra", a, ()), ("rb", b, ("--connect", a, "--pace", "0.1"))):
        procs.start(
            f"world-{run}",
            "world",
            "--scenario",
            str(scenario),
            "--listen",
            listen,
            "--run-id",
            run,
            "--record",
            str(tmp_path / f"{run}.mcap"),
            "--summary",
            str(tmp_path / f"{run}.json"),
            *extra,
        )
        procs.start(f"seeker-{run}", "seeker", "--connect", a, "--run-id", run)
        procs.start(f"supporter-{run}", "supporter", "--connect", a, "--run-id", run)
    outs = {}
    for name in list(procs.procs):
        code, outs[name] = procs.wait(name)
        assert code == 0, f"{name}: {outs[name]}"
    assert (
        "run ra done; still routing run(s) rb (their robots use this router) until they end, "
        "at most 600 s" in outs["world-ra"]
    )
    ra, rb = (json.loads((tmp_path / f"{r}.json").read_text()) for r in ("ra", "rb"))
    assert ra["payloads"] == rb["payloads"] and ra["run_id"] != rb["run_id"]
    assert {c.topic.split("/")[1] for c in _channels(tmp_path / "rb.mcap")} == {"rb"}


def _channels(path: Path) -> list:
    with open(path, "rb") as fh:
        return list(make_reader(fh).get_summary().channels.values())
