"""Start-up, shutdown and I/O failures: one line each, the right exit code, never a traceback;
and the run survives what it should: robots started before the world, a frozen robot.

Every message below is asserted exactly: a user reads it to know what to fix.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tools.experiments.inprocess import run_episode
from tools.runtime.net import free_port
from world.scenario import load_scenario

from .procs import Procs, start_two_worlds, start_world
from .test_distributed import wait_for_moves

pytestmark = pytest.mark.integration


def commap(*args: str, timeout: float = 60) -> tuple[int, str]:
    p = subprocess.run(
        [sys.executable, "-m", "tools.cli", "-q", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    return p.returncode, (p.stdout + p.stderr).strip()


def one_line(out: str) -> str:
    """The one line a process said under ``--quiet`` (besides a robot's "no world yet", if it
    started first): its status lines are off, its errors never are."""
    assert "Traceback" not in out and "Error:" not in out.replace("error:", ""), out
    lines = [ln for ln in out.splitlines() if " yet; trying again for up to " not in ln]
    assert len(lines) == 1, out
    return lines[0].strip()


def test_port_in_use(scenario: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        code, out = commap(
            "world", "--scenario", str(scenario), "--listen", f"tcp/127.0.0.1:{port}"
        )
    assert code == 1
    assert one_line(out) == (
        f"commap world: error: cannot listen on tcp/127.0.0.1:{port}: the address is already in "
        "use (another world?); choose a free port with --listen"
    )


@pytest.mark.parametrize(
    ("role", "flag", "value", "code", "message"),
    [
        (
            "world",
            "--listen",
            "tcp/127.0.0.1",
            64,
            "commap world: error: --listen 'tcp/127.0.0.1' is not an endpoint; write "
            "<protocol>/<host>:<port>, e.g. tcp/127.0.0.1:7447",
        ),
        (
            "world",
            "--listen",
            "tcp/10.255.255.254:7447",
            1,
            "commap world: error: cannot listen on tcp/10.255.255.254:7447: not an address of this "
            "machine; give one of its addresses (or 0.0.0.0) with --listen",
        ),
        (
            "seeker",
            "--connect",
            "http/127.0.0.1:80",
            64,
            "commap seeker: error: --connect 'http/127.0.0.1:80': protocol 'http' is not one of "
            "tcp, tls, udp, quic",
        ),
        (
            "supporter",
            "--connect",
            "tcp/127.0.0.1:70000",
            64,
            "commap supporter: error: --connect 'tcp/127.0.0.1:70000': port 70000 is not in 1..65535",
        ),
        (
            "world",
            "--run-id",
            "a/b",
            64,
            "commap world: error: --run-id: run id 'a/b' must be 1-64 characters of A-Z, a-z, 0-9, '_', '.', '-'",
        ),
        (
            "seeker",
            "--run-id",
            "*",
            64,
            "commap seeker: error: --run-id: run id '*' must be 1-64 characters of A-Z, a-z, 0-9, '_', '.', '-'",
        ),
    ],
)
def test_bad_flags(
    role: str, flag: str, value: str, code: int, message: str, scenario: Path
) -> None:
    """A malformed value is a usage error (64); an address that is not ours, a failure (1)."""
    args = ["--scenario", str(scenario)] if role == "world" else []
    got, out = commap(role, *args, flag, value)
    assert got == code
    assert one_line(out) == message


@pytest.mark.parametrize(
    ("record", "force", "code", "why"),
    [
        ("dir", False, 64, "{path} is a directory; give a file path"),
        ("/dev/full", False, 64, "{path} exists; give another path, or --force to replace it"),
        (  # a full disk at start: --force writes to the device, it never unlinks it
            "/dev/full",
            True,
            1,
            "cannot write the recording {path}: No space left on device; choose another "
            "--record path (or --record '' for none)",
        ),
        (
            "/proc/x.mcap",
            False,
            1,
            "cannot write the recording {path}: No such file or directory; choose another "
            "--record path (or --record '' for none)",
        ),
    ],
)
def test_record_cannot_be_written(
    scenario: Path, tmp_path: Path, record: str, force: bool, code: int, why: str
) -> None:
    """A path that cannot be a recording is a usage error (64) before anything starts; one the
    system refuses to write, a failure (1). Either way one line naming the file and why."""
    path = str(tmp_path) if record == "dir" else record
    got, out = commap(
        "world",
        "--scenario",
        str(scenario),
        "--listen",
        f"tcp/127.0.0.1:{free_port()}",
        "--record",
        path,
        *(["--force"] if force else []),
    )
    assert got == code
    assert one_line(out) == "commap world: error: " + why.format(path=path)
    assert Path("/dev/full").is_char_device()  # never unlinked


def test_no_world_within_the_join_timeout() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    t0 = time.monotonic()
    code, out = commap("seeker", "--connect", endpoint, "--join-timeout", "2")
    assert code == 1 and time.monotonic() - t0 < 15
    assert "Traceback" not in out
    assert out.splitlines() == [
        f"commap seeker: no world at {endpoint} yet; trying again for up to 2 s (--join-timeout)",
        f"commap seeker: error: no world reachable at {endpoint} within 2 s; start `commap world "
        f"--listen {endpoint}` or fix --connect",
    ]


def _world(procs: Procs, scenario: Path, endpoint: str, tmp: Path, *extra: str, **kw) -> None:
    start_world(procs, "f1", scenario, endpoint, tmp, "-q", *extra, **kw)


def _robots(procs: Procs, endpoint: str, *extra: str) -> None:
    procs.start("seeker", "-q", "seeker", "--connect", endpoint, *extra)
    procs.start("supporter", "-q", "supporter", "--connect", endpoint, *extra)


# below a whole run's recording (~20 kB, chunked and compressed), above its start (~5 kB)
FILE_LIMIT = 8192


def _limit_file_size() -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (FILE_LIMIT, FILE_LIMIT))


def test_recording_fails_mid_run(procs: Procs, scenario: Path, tmp_path: Path) -> None:
    """The disk fills (here: a file-size limit) mid-run: the world names the file and why, the
    robots stop at once, and what was written is kept."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    no_shm = tmp_path / "no-shm.json5"  # Zenoh's shared-memory segment is a file, too
    no_shm.write_text("{ transport: { shared_memory: { enabled: false } } }")
    # paced, so the recorder's flushes (every 0.5 s) come mid-run on a quiet machine too: a
    # run quicker than one flush period would fill the file only at its finish
    pace = ("--config", str(no_shm), "--pace", "0.05")
    _world(procs, scenario, endpoint, tmp_path, *pace, preexec_fn=_limit_file_size)
    _robots(procs, endpoint)
    code, out = procs.wait("world", 60)
    t0 = time.monotonic()
    assert code == 1
    rec = tmp_path / "run.mcap"
    line = one_line(out)
    assert line.startswith(f"commap world: error: the recording {rec} failed at tick ")
    assert line.endswith(
        f": File too large; what came before is in the file (`commap recover {rec}` indexes it)"
    )
    for role in ("seeker", "supporter"):
        rcode, rout = procs.wait(role, 10)
        assert rcode == 2, rout
        assert f"commap {role}: run aborted: world: the recording {rec} failed" in rout
    assert time.monotonic() - t0 < 20  # at once: not after the robots' --peer-timeout (60 s)
    assert 4000 < rec.stat().st_size <= FILE_LIMIT


def test_sigterm_on_a_robot(procs: Procs, scenario: Path, tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, scenario, endpoint, tmp_path, "--pace", "0.1")
    _robots(procs, endpoint)
    wait_for_moves(endpoint, "f1", 5)
    os.kill(procs.procs["seeker"].pid, signal.SIGTERM)
    code, out = procs.wait("seeker", 20)
    assert (code, one_line(out)) == (2, "commap seeker: stopped by a signal; the run is aborted")
    code, out = procs.wait("world", 20)
    assert code == 2
    assert one_line(out).startswith("commap world: peer lost: run 'f1' aborted by a robot at tick ")
    assert out.strip().endswith(": seeker: stopped by a signal")
    code, out = procs.wait("supporter", 20)
    assert (code, one_line(out)) == (
        2,
        "commap supporter: run aborted: seeker: stopped by a signal",
    )


def _same_as_in_process(summary: Path, scenario: Path) -> None:
    got = json.loads(summary.read_text())
    ref = run_episode(load_scenario(scenario), "as")
    assert got["payloads"] == [p.hex() for p in ref.payloads]
    assert [tuple(c) for c in got["trail"]] == ref.trail and got["cost"] == ref.cost


def test_robots_started_20_s_before_the_world(procs: Procs, scenario: Path, tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _robots(procs, endpoint)
    time.sleep(20)
    assert all(procs.procs[r].poll() is None for r in ("seeker", "supporter"))
    _world(procs, scenario, endpoint, tmp_path)
    for name in ("world", "seeker", "supporter"):
        code, out = procs.wait(name)
        assert code == 0, f"{name}: {out}"
        if name != "world":  # said once, not once per attempt
            assert out.count(f"commap {name}: no world at {endpoint} yet") == 1, out
    _same_as_in_process(tmp_path / "summary.json", scenario)


def test_a_robot_frozen_for_20_s(procs: Procs, scenario: Path, tmp_path: Path) -> None:
    """SIGSTOP for 20 s (under the 60 s peer timeout): the run ends as an unbroken one."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, scenario, endpoint, tmp_path, "--pace", "0.05")
    _robots(procs, endpoint)
    wait_for_moves(endpoint, "f1", 5)
    pid = procs.procs["supporter"].pid
    os.kill(pid, signal.SIGSTOP)
    time.sleep(20)
    os.kill(pid, signal.SIGCONT)
    for name in ("world", "seeker", "supporter"):
        code, out = procs.wait(name)
        assert code == 0, f"{name}: {out}"
    _same_as_in_process(tmp_path / "summary.json", scenario)


def test_a_frozen_robot_whose_link_closed_catches_up(
    procs: Procs, scenario: Path, tmp_path: Path
) -> None:
    """A 1 s lease closes the frozen Supporter's link: what the world sent meanwhile is lost. It
    reconnects, the world sends the tick's Senses again, repeats are answered with the same
    bytes and dropped: the same bytes as an unbroken run, and a recording without duplicates."""
    conf = tmp_path / "short-lease.json5"
    conf.write_text("{ transport: { link: { tx: { lease: 1000 } } } }")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, scenario, endpoint, tmp_path, "--pace", "0.05", "--config", str(conf))
    procs.start("seeker", "seeker", "--connect", endpoint)
    procs.start("supporter", "supporter", "--connect", endpoint, "--config", str(conf))
    wait_for_moves(endpoint, "f1", 5)
    pid = procs.procs["supporter"].pid
    os.kill(pid, signal.SIGSTOP)
    time.sleep(5)
    os.kill(pid, signal.SIGCONT)
    for name in ("world", "seeker", "supporter"):
        code, out = procs.wait(name)
        assert code == 0, f"{name}: {out}"
    _same_as_in_process(tmp_path / "summary.json", scenario)
    from mcap.reader import make_reader

    with open(tmp_path / "run.mcap", "rb") as fh:
        topics = [c.topic for _, c, _ in make_reader(fh).iter_messages()]
    ref = run_episode(load_scenario(scenario), "as")
    assert topics.count("commap/f1/abstraction") == len(ref.payloads)
    assert topics.count("commap/f1/move") == ref.steps


def test_past_the_peer_timeout(procs: Procs, scenario: Path, tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, scenario, endpoint, tmp_path, "--pace", "0.05", "--peer-timeout", "4")
    _robots(procs, endpoint)
    wait_for_moves(endpoint, "f1", 5)
    os.kill(procs.procs["supporter"].pid, signal.SIGSTOP)
    t0 = time.monotonic()
    code, out = procs.wait("world", 30)
    assert 4 <= time.monotonic() - t0 < 10
    assert code == 2
    line = one_line(out)
    assert line.startswith("commap world: peer lost: tick ")
    assert line.endswith(": the supporter sent nothing for 4 s (--peer-timeout 4 s)")
    assert procs.wait("seeker", 10)[0] == 2
    os.kill(procs.procs["supporter"].pid, signal.SIGKILL)


def test_two_worlds_greet_robots_without_a_run_id(
    procs: Procs, scenario: Path, tmp_path: Path
) -> None:
    """Each robot serves the first world that greets it and refuses the other: no crash, and a
    world that got both robots completes; one that did not says who did not join."""
    a = start_two_worlds(procs, scenario, "--join-timeout", "15")
    time.sleep(3)  # both worlds greet
    _robots(procs, a)
    outs = {name: procs.wait(name) for name in ("w1", "w2", "seeker", "supporter")}
    assert all("Traceback" not in out for _, out in outs.values()), outs
    assert outs["seeker"][0] in (0, 2) and outs["supporter"][0] in (0, 2), outs
    for w in ("w1", "w2"):
        code, out = outs[w]
        assert code == 0 or (code == 1 and "did not join run" in out), outs
    assert sum(outs[w][0] == 0 for w in ("w1", "w2")) <= 1


def test_no_router_to_join(scenario: Path) -> None:
    other = f"tcp/127.0.0.1:{free_port()}"
    code, out = commap(
        "world",
        "--scenario",
        str(scenario),
        "--listen",
        f"tcp/127.0.0.1:{free_port()}",
        "--connect",
        other,
        "--join-timeout",
        "2",
        "--record",
        "",
    )
    assert code == 1
    assert one_line(out) == (
        f"commap world: error: no router reachable at {other} within --join-timeout; start that "
        "world first or fix --connect"
    )
