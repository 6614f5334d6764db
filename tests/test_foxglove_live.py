"""Live Foxglove views (``world --foxglove``, ``replay --foxglove``) read by an independent client:
Foxglove's own TypeScript client, ``@foxglove/ws-protocol`` (tests/js/foxglove_client.mjs).

What is checked against the recording: every channel's schema (the published one, byte for byte
in meaning), the messages per channel (those ``commap export`` writes for the same recording),
and that every grid's bytes decode to the recording's estimate (a fresh Seeker fed the recorded
bytes: ``replay_steps``, what ``replay --verify`` checks) and true map. Bad input: a port in use,
clients that never read or send garbage, a server process that dies or falls behind, a damaged
recording.
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import select
import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from mcap.reader import make_reader

from tools.cliutil import parse_endpoint
from tools.recording import feed
from tools.recording.foxglove import CELL, TOPICS, export, schema
from tools.recording.grouping import ticks
from tools.recording.model import Recording, open_recording
from tools.recording.replay import Replayer
from tools.runtime.net import free_port

from .js_tools import JS, node_ready
from .procs import Procs

pytestmark = pytest.mark.integration


class Clients:
    """Node clients started by a test, killed by PID at the end."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen[str]] = []

    def start(self, port: int, seconds: float = 120, mode: str = "") -> subprocess.Popen[str]:
        argv = ["node", str(JS / "foxglove_client.mjs"), f"ws://127.0.0.1:{port}", str(seconds)]
        p = subprocess.Popen(
            argv + ([mode] if mode else []),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.procs.append(p)
        return p

    def kill_all(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


@pytest.fixture
def clients() -> Iterator[Clients]:
    why = node_ready()
    if why:
        pytest.skip(why)
    c = Clients()
    try:
        yield c
    finally:
        c.kill_all()


def wait_line(p: subprocess.Popen[str], needle: str, timeout: float = 90) -> str:
    """Read ``p``'s stdout until a line holding ``needle`` (bounded); returns what was read."""
    assert p.stdout is not None
    deadline, seen = time.monotonic() + timeout, ""
    while time.monotonic() < deadline:
        if not select.select([p.stdout], [], [], 0.5)[0]:
            if p.poll() is not None:
                break
            continue
        line = p.stdout.readline()
        if not line:
            break
        seen += line
        if needle in line:
            return seen
    raise AssertionError(f"no line with {needle!r} within {timeout} s; got:\n{seen}")


def result(p: subprocess.Popen[str], timeout: float = 120) -> dict[str, Any]:
    out, err = p.communicate(timeout=timeout)
    assert p.returncode == 0, err
    return json.loads(out.splitlines()[-1])


def recorded_estimates(rec: Recording) -> list[npt.NDArray[np.float64]]:
    """The Seeker's estimate after every tick, decoded from the recorded bytes alone (a second
    decoder on the knowledge they give: what ``replay --verify`` holds the Seeker to)."""
    run = ticks(rec)
    rp = Replayer(rec.config, check=True)
    return [rp.reference(t, run.helped(rec.config, t.tick)) for t in run.ticks]


def check_against_recording(got: dict[str, Any], recording: Path, tmp: Path) -> None:
    """The client's channels, counts and grids against the recording."""
    chans = {c["topic"]: c for c in got["channels"]}
    assert set(chans) == set(TOPICS)
    for topic, c in chans.items():
        assert c["encoding"] == "json" and c["schemaEncoding"] == "jsonschema"
        assert c["schemaName"] == TOPICS[topic]
        assert json.loads(c["schema"]) == json.loads(schema(TOPICS[topic]))
    rec = open_recording(recording)
    exported = tmp / f"{recording.stem}-viz.mcap"
    export(rec, exported, overwrite=True)
    want: dict[str, int] = {}
    with open(exported, "rb") as fh:
        for _, ch, _ in make_reader(fh).iter_messages():
            if ch.topic in TOPICS:
                want[ch.topic] = want.get(ch.topic, 0) + 1
    assert got["counts"] == want
    estimates = recorded_estimates(open_recording(recording))
    assert len(got["grids"]["/viz/estimate"]) == len(estimates) == want["/viz/estimate"]
    shape = rec.config.shape
    for text, x in zip(got["grids"]["/viz/estimate"], estimates, strict=True):
        cells = np.frombuffer(base64.b64decode(json.loads(text)["data"]), dtype=CELL)
        occupancy = cells["occupancy"].reshape(shape)[::-1]  # the bottom row first
        assert np.array_equal(occupancy, x.reshape(shape).astype(np.float32))
    (truth_text,) = got["grids"]["/viz/true_map"]
    cells = np.frombuffer(base64.b64decode(json.loads(truth_text)["data"]), dtype=CELL)
    assert np.array_equal(cells["occupancy"].reshape(shape)[::-1], rec.truth.astype(np.float32))


def start_world(procs: Procs, scenario: Path, tmp: Path, port: int, *extra: str) -> str:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    w = procs.start(
        "world",
        "world",
        "--scenario",
        str(scenario),
        "--listen",
        endpoint,
        "--record",
        str(tmp / "live.mcap"),
        "--foxglove",
        str(port),
        *extra,
    )
    wait_line(w, "Foxglove live view on ws://127.0.0.1")
    return endpoint


def start_robots(procs: Procs, endpoint: str) -> None:
    procs.start("seeker", "seeker", "--connect", endpoint)
    procs.start("supporter", "supporter", "--connect", endpoint)


def test_a_live_run_and_its_replay_reach_an_independent_client(
    procs: Procs, clients: Clients, scenario: Path, tmp_path: Path
) -> None:
    port = free_port()
    endpoint = start_world(procs, scenario, tmp_path, port)
    client = clients.start(port)
    wait_line(client, f"subscribed {len(TOPICS)}", 30)
    start_robots(procs, endpoint)
    for name in ("world", "seeker", "supporter"):
        code, out = procs.wait(name, 180)
        assert code == 0, out
    got = result(client)
    assert got["why"] == "closed"  # the server closed when the run ended, after every view
    check_against_recording(got, tmp_path / "live.mcap", tmp_path)

    port = free_port()
    rep = procs.start(
        "replay", "replay", str(tmp_path / "live.mcap"), "--foxglove", str(port), "--rate", "20"
    )
    wait_line(rep, f"on ws://127.0.0.1:{port}")
    client = clients.start(port)
    code, out = procs.wait("replay", 120)
    assert code == 0 and "pass 1" in out, out
    check_against_recording(result(client), tmp_path / "live.mcap", tmp_path)


def test_clients_that_never_read_or_send_garbage_do_not_harm_the_run(
    procs: Procs, clients: Clients, scenario: Path, tmp_path: Path
) -> None:
    """A client that subscribes and then never reads, one that sends bytes of no protocol, one
    that vanishes mid-run: the run ends as usual, its recording verifies, and a normal client
    gets every view."""
    port = free_port()
    endpoint = start_world(procs, scenario, tmp_path, port)
    stall = clients.start(port, 300, "stall")
    garbage = clients.start(port, 120, "garbage")
    vanish = clients.start(port)
    normal = clients.start(port)
    for c in (stall, garbage, vanish, normal):
        wait_line(c, "subscribed", 30)
    start_robots(procs, endpoint)
    time.sleep(2)
    os.kill(vanish.pid, signal.SIGKILL)  # a client that vanishes mid-run, without a goodbye
    for name in ("world", "seeker", "supporter"):
        code, out = procs.wait(name, 180)
        assert code == 0, out
    check_against_recording(result(normal), tmp_path / "live.mcap", tmp_path)
    procs.start("verify", "replay", str(tmp_path / "live.mcap"), "--verify")
    code, out = procs.wait("verify", 120)
    assert code == 0 and "verified" in out, out
    assert stall.poll() is None or stall.returncode == 0  # never waited for: still stalled


def test_a_port_in_use_is_one_line(procs: Procs, scenario: Path, tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        procs.start("world", "world", "--scenario", str(scenario), "--foxglove", str(port))
        code, out = procs.wait("world", 120)
        assert code == 1, out
        assert out.strip() == (
            f"commap world: error: cannot serve the Foxglove live view on 127.0.0.1:{port}: "
            "Failed to bind port: Address already in use (os error 98); choose another port "
            "(--foxglove PORT, 0 for any free one)"
        )
        assert not (tmp_path / "runs").exists()  # nothing recorded: the run never started
    procs.start("bad", "world", "--scenario", str(scenario), "--foxglove", "x:y")
    code, out = procs.wait("bad", 60)
    assert code == 64 and "'x:y': PORT must be a number" in out, out


def test_replay_of_a_damaged_recording_is_one_line(
    procs: Procs, scenario: Path, tmp_path: Path
) -> None:
    from .recording_helpers import make_recording, small_scenario

    make_recording(tmp_path / "run.mcap", small_scenario(tmp_path))
    data = bytearray((tmp_path / "run.mcap").read_bytes())
    data[len(data) // 2] ^= 0xFF  # inside a chunk: its CRC fails
    (tmp_path / "bad.mcap").write_bytes(bytes(data))
    port = free_port()
    procs.start("replay", "replay", str(tmp_path / "bad.mcap"), "--foxglove", str(port))
    code, out = procs.wait("replay", 60)
    assert code == 1 and len(out.strip().splitlines()) == 1, out
    assert "damaged" in out and "commap doctor" in out, out


# ---- the world's side of the pipe, without a network ----------------------------------------


def test_a_server_process_that_dies_is_one_line_and_never_blocks() -> None:
    said: list[str] = []
    f = feed.Feed("127.0.0.1", 0, said.append)
    f.start({"run_id": "t"}, np.zeros((4, 4)))
    os.kill(f.proc.pid, signal.SIGKILL)
    f.proc.wait(10)
    assert not os.get_blocking(f.fd)  # a write can never wait on the process
    for i in range(2000):
        f.message("commap/t/move", bytes(64), i)
    assert len(said) == 1 and "the Foxglove server process ended" in said[0], said
    f.close()


def test_a_server_process_that_falls_behind_is_dropped(monkeypatch: pytest.MonkeyPatch) -> None:
    """A stopped server process (SIGSTOP: it reads nothing) fills the pipe; the world's side
    holds at most MAX_BACKLOG_BYTES, then drops the live view with one line."""
    monkeypatch.setattr(feed, "MAX_BACKLOG_BYTES", 4 << 20)
    said: list[str] = []
    f = feed.Feed("127.0.0.1", 0, said.append)
    os.kill(f.proc.pid, signal.SIGSTOP)
    try:
        for i in range(20_000):
            f.message("commap/t/sense/seeker", bytes(1000), i)
        assert f.dead and len(said) == 1 and "fell 4 MiB behind" in said[0], said
    finally:
        with contextlib.suppress(ProcessLookupError):  # dropped: it was killed (by PID)
            os.kill(f.proc.pid, signal.SIGCONT)
        f.close()


def test_endpoints_and_the_loopback_rule() -> None:
    assert parse_endpoint("8765") == ("127.0.0.1", 8765)
    assert parse_endpoint("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_endpoint("[::1]:9000") == ("::1", 9000)
    for bad in ("x", "1:2:x", "70000", ""):
        with pytest.raises(ValueError, match="PORT must be a number"):
            parse_endpoint(bad)
    assert feed.exposure_warning("127.0.0.1", 1) is None
    assert feed.exposure_warning("localhost", 1) is None
    warning = feed.exposure_warning("0.0.0.0", 8765)
    assert warning is not None and "anyone who reaches that port can watch the run" in warning


def test_a_client_that_subscribes_late_is_sent_the_map_and_route(
    procs: Procs, clients: Clients, tmp_path: Path
) -> None:
    """The true map and the Supporter's route go out once, at the start; a client that comes
    in the middle of a replay is sent them when it subscribes (and the rest from then on)."""
    from .recording_helpers import make_recording, small_scenario

    make_recording(tmp_path / "run.mcap", small_scenario(tmp_path))
    rec = open_recording(tmp_path / "run.mcap")
    seconds = (rec.messages[-1].log_time - rec.messages[0].log_time) / 1e9
    rate = seconds / 6  # the replay lasts about 6 s, whatever the recording's pace was
    port = free_port()
    rep = procs.start(
        "replay", "replay", str(tmp_path / "run.mcap"), "--foxglove", str(port), "--rate", str(rate)
    )
    wait_line(rep, f"on ws://127.0.0.1:{port}")
    first = clients.start(port)
    wait_line(first, "subscribed", 30)
    time.sleep(3)  # about half of the replay
    late = clients.start(port)
    code, out = procs.wait("replay", 120)
    assert code == 0, out
    got = result(late)
    assert got["counts"]["/viz/true_map"] == got["counts"]["/viz/supporter_route"] == 1
    (text,) = got["grids"]["/viz/true_map"]
    cells = np.frombuffer(base64.b64decode(json.loads(text)["data"]), dtype=CELL)
    assert np.array_equal(
        cells["occupancy"].reshape(rec.truth.shape)[::-1], rec.truth.astype(np.float32)
    )
    assert 0 < got["counts"]["/viz/estimate"] < result(first)["counts"]["/viz/estimate"]
