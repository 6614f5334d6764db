"""Timeouts that mean what they say (issue 25) and a start-up that names what went wrong
(issue 24): every role gives its peer ``--peer-timeout`` from the peer's last sign of life, and
no more; a world that fails tells its robots; a robot that answered and went away is named; a
finished world does not route a stranger's run; robots without ``--run-id`` on a shared router
say so at once. Time bounds are generous (two loaded cores) but below what the old rules took."""

from __future__ import annotations

import os
import re
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import zenoh

from protocol import keys
from tools.recording.doctor import diagnose
from tools.runtime.net import connect_client, free_port, zenoh_config

from .procs import Procs, start_two_worlds, start_world
from .test_distributed import wait_for_moves

pytestmark = pytest.mark.integration


def _world(procs: Procs, scenario: Path, endpoint: str, tmp: Path, *extra: str) -> None:
    start_world(procs, "t5", scenario, endpoint, tmp, *extra)


@contextmanager
def client(endpoint: str) -> Iterator[zenoh.Session]:
    class Args:
        config = None
        connect = endpoint

    conf = zenoh_config(Args(), router=False)  # type: ignore[arg-type]
    with connect_client(conf, "test", endpoint, 30) as s:
        yield s


@contextmanager
def fake_seeker(endpoint: str) -> Iterator[threading.Event]:
    """A Seeker that answers the hello and declares its joined token, and no more (a robot
    killed or frozen while it sets up); leaving the block closes its session (it dies)."""
    answered = threading.Event()
    with client(endpoint) as s:
        tokens: list[zenoh.LivelinessToken] = []

        def on_hello(q: zenoh.Query) -> None:
            if not answered.is_set():
                answered.set()
            q.reply(str(q.key_expr), b"ok")

        qbl = s.declare_queryable(keys.hello("t5", "seeker"), on_hello)
        assert answered.wait(30)
        tokens.append(s.liveliness().declare_token(keys.joined("t5", "seeker")))
        yield answered
        qbl.undeclare()


def test_a_robot_that_answered_and_died_is_named(
    procs: Procs, scenario: Path, tmp_path: Path
) -> None:
    """It answered, set up for a moment, then its process ended: waited for (it may be back)
    up to --peer-timeout from when it went away, then named, not "did not join" at the join
    timeout."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, scenario, endpoint, tmp_path, "--mode", "u", "--peer-timeout", "3")
    with fake_seeker(endpoint):
        time.sleep(1.0)
    t0 = time.monotonic()
    code, out = procs.wait("world", 60)
    assert code == 1, out
    assert time.monotonic() - t0 < 3 + 15
    line = out.strip().splitlines()[-1]
    assert re.fullmatch(
        r"commap world: error: the seeker answered the hello of run 't5' [0-9.]+ s after the "
        r"start, then went away [0-9.]+ s after it \(its process ended, or it froze or was cut "
        r"off past its link's lease\) and was not back within --peer-timeout 3 s",
        line,
    ), line


def test_a_robot_still_setting_up_at_the_join_timeout_is_named(
    procs: Procs, scenario: Path, tmp_path: Path
) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, scenario, endpoint, tmp_path, "--mode", "u", "--join-timeout", "4")
    with fake_seeker(endpoint):
        code, out = procs.wait("world", 60)
    assert code == 1, out
    line = out.strip().splitlines()[-1]
    assert re.fullmatch(
        r"commap world: error: the seeker answered the hello of run 't5' [0-9.]+ s after the "
        r"start but was still setting up [0-9]+ s later \(frozen, or compiling its kernels on "
        r"a loaded machine: a first run compiles them once\)",
        line,
    ), line


def test_a_robot_waiting_for_the_other_is_kept_by_the_worlds_router(
    procs: Procs, scenario: Path, tmp_path: Path
) -> None:
    """The Seeker has joined; the Supporter comes 12 s later: the world sends the Seeker nothing
    meanwhile, but its router answers the Seeker's probes, so a 5 s peer timeout does not end
    the Seeker's wait. Then the run is an ordinary one."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, scenario, endpoint, tmp_path, "--peer-timeout", "5")
    procs.start("seeker", "seeker", "--connect", endpoint, "--peer-timeout", "5")
    time.sleep(12)
    assert procs.procs["seeker"].poll() is None, procs.wait("seeker")[1]
    procs.start("supporter", "supporter", "--connect", endpoint, "--peer-timeout", "5")
    for name in ("world", "seeker", "supporter"):
        code, out = procs.wait(name)
        assert code == 0, f"{name}: {out}"


def test_a_robot_that_wakes_after_its_world_died_stops_at_once(
    procs: Procs, scenario: Path, tmp_path: Path
) -> None:
    """Frozen 12 s while its world was killed: it counts the world's silence from before the
    freeze, so it stops as it wakes, saying how long the world has been silent."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, scenario, endpoint, tmp_path, "--peer-timeout", "5")
    procs.start("seeker", "seeker", "--connect", endpoint, "--peer-timeout", "5")
    wait_joined(endpoint, "seeker")
    seeker = procs.procs["seeker"].pid
    os.kill(seeker, signal.SIGSTOP)
    os.kill(procs.procs["world"].pid, signal.SIGKILL)
    time.sleep(12)
    os.kill(seeker, signal.SIGCONT)
    t0 = time.monotonic()
    code, out = procs.wait("seeker", 60)
    assert code == 2, out
    assert time.monotonic() - t0 < 5, out
    m = re.search(
        r"commap seeker: nothing from the world for (\d+) s \(over --peer-timeout 5 s\)", out
    )
    assert m is not None and int(m.group(1)) >= 11, out


def wait_joined(endpoint: str, role: str, timeout: float = 60) -> None:
    """Until ``role``'s alive token of run t5 is on the network (bounded)."""
    with client(endpoint) as s:
        give_up = time.monotonic() + timeout
        while time.monotonic() < give_up:
            if any(r.ok for r in s.liveliness().get(keys.alive("t5", role), timeout=1.0)):
                return
            time.sleep(0.2)
    raise AssertionError(f"the {role} did not join within {timeout} s")


def test_a_frozen_world_is_given_the_peer_timeout_and_no_more(
    procs: Procs, scenario: Path, tmp_path: Path
) -> None:
    """SIGSTOP on the world mid-run: each robot stops one peer timeout (8 s) after the world's
    last message, not when its token goes at the lease and a timeout later (16 s). The world,
    woken, finds its robots silent past its own timeout: 2 2 2 and a whole recording."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, scenario, endpoint, tmp_path, "--pace", "0.05", "--peer-timeout", "8")
    for role in ("seeker", "supporter"):
        procs.start(role, role, "--connect", endpoint, "--peer-timeout", "8")
    wait_for_moves(endpoint, "t5", 5)
    world = procs.procs["world"].pid
    os.kill(world, signal.SIGSTOP)
    t0 = time.monotonic()
    try:
        for role in ("seeker", "supporter"):
            code, out = procs.wait(role, 60)
            assert code == 2, out
            m = re.search(rf"commap {role}: nothing from the world for (\d+) s \(over --pe", out)
            assert m is not None and 8 <= int(m.group(1)) <= 13, out
        assert time.monotonic() - t0 < 8 + 6
    finally:
        os.kill(world, signal.SIGCONT)
    code, out = procs.wait("world", 60)
    assert code == 2, out
    d = diagnose(tmp_path / "run.mcap")
    assert d.ok and d.aborted is not None, d.problems


def test_a_world_frozen_below_the_peer_timeout_ends_as_an_unbroken_run(
    procs: Procs, scenario: Path, tmp_path: Path
) -> None:
    """SIGSTOP on the world for 6 s of a 12 s peer timeout: the robots' probes go unanswered
    that long, which is not past the timeout; the run then ends 0 0 0 with the bytes of an
    unbroken run (the in-process one)."""
    from .test_faults import _same_as_in_process

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, scenario, endpoint, tmp_path, "--pace", "0.05", "--peer-timeout", "12")
    for role in ("seeker", "supporter"):
        procs.start(role, role, "--connect", endpoint, "--peer-timeout", "12")
    wait_for_moves(endpoint, "t5", 5)
    world = procs.procs["world"].pid
    os.kill(world, signal.SIGSTOP)
    time.sleep(6)
    os.kill(world, signal.SIGCONT)
    for name in ("world", "seeker", "supporter"):
        code, out = procs.wait(name, 120)
        assert code == 0, f"{name}: {out}"
    _same_as_in_process(tmp_path / "summary.json", scenario)


@pytest.mark.parametrize(
    "team", [False, True], ids=["pair", "team: seeker/1 and supporter/2, not robot 0"]
)
def test_a_world_that_cannot_record_tells_its_robots(
    procs: Procs, scenario: Path, tmp_path: Path, team: bool
) -> None:
    """The disk is full as the world starts (here /dev/full): the robots waiting for it stop
    at once with the world's reason instead of waiting out their 60 s join timeout. (A robot
    that is not trying to connect yet cannot be told: the test starts the world once both
    have said that they are waiting for it.)"""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    said = {}
    for role, index in (("seeker", "1"), ("supporter", "2")):
        said[role] = tmp_path / f"{role}.txt"
        extra = ("--index", index) if team else ()
        with open(said[role], "w") as fh:
            procs.start(role, "-q", role, "--connect", endpoint, *extra, stdout=fh)
    give_up = time.monotonic() + 60
    while not all("no world at" in p.read_text() for p in said.values()):
        assert time.monotonic() < give_up, {r: p.read_text() for r, p in said.items()}
        time.sleep(0.2)
    procs.start(
        "world",
        "-q",
        "world",
        "--scenario",
        "team" if team else str(scenario),
        "--listen",
        endpoint,
        "--record",
        "/dev/full",
        "--force",
    )
    code, out = procs.wait("world", 60)
    assert code == 1
    assert out.strip() == (
        "commap world: error: cannot write the recording /dev/full: No space left on device; "
        "choose another --record path (or --record '' for none)"
    )
    t0 = time.monotonic()
    for role in ("seeker", "supporter"):
        code, _ = procs.wait(role, 60)
        out = said[role].read_text()
        assert code == 2, out
        assert re.search(
            rf"commap {role}: run \S+ aborted before it started: world: cannot write the "
            "recording /dev/full: No space left on device",
            out,
        ), out
    assert time.monotonic() - t0 < 20


def test_a_strangers_world_token_does_not_keep_a_world_routing(
    procs: Procs, scenario: Path, tmp_path: Path
) -> None:
    """Open mode: anyone may declare commap/zzz/alive/world on the router. A finished world
    routes only runs whose robots are on it, so it ends as soon as its own run has."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, scenario, endpoint, tmp_path)
    with client(endpoint) as s:
        token = s.liveliness().declare_token(keys.alive("zzz", "world"))
        for role in ("seeker", "supporter"):
            procs.start(role, role, "--connect", endpoint)
        for name in ("seeker", "supporter", "world"):
            code, out = procs.wait(name, 120)
            assert code == 0, f"{name}: {out}"
        assert "still routing" not in out
        token.undeclare()


def test_robots_without_run_ids_on_a_shared_router_say_so_at_once(
    procs: Procs, scenario: Path
) -> None:
    """Two worlds on one router and two robots of each role without --run-id: whoever greets
    whom, every process ends well before the old 62-122 s, and every one that fails names
    --run-id (a world seeing two robots of a role, a robot refusing the other world, a world
    refused by a robot, a robot whose world aborted for that reason)."""
    a = start_two_worlds(procs, scenario, "--join-timeout", "20", "--peer-timeout", "10")
    time.sleep(3)  # both worlds greet
    for k in (1, 2):
        for role in ("seeker", "supporter"):
            procs.start(f"{role}{k}", role, "--connect", a, "--peer-timeout", "10")
    t0 = time.monotonic()
    outs = {name: procs.wait(name, 120) for name in list(procs.procs)}
    assert time.monotonic() - t0 < 20 + 30, outs
    assert all("Traceback" not in out for _, out in outs.values()), outs
    for name, (code, out) in outs.items():
        assert code in (0, 1, 2), (name, out)
        if code:
            assert "--run-id" in out, (name, out)


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)  # what a terminal gives its foreground job


def test_ctrl_c_on_a_robot_leaves_one_abort_in_a_whole_recording(
    procs: Procs, scenario: Path, tmp_path: Path
) -> None:
    """Ctrl-C (SIGINT) on a Seeker started by hand: its Abort is the recording's only one, the
    file is finished, and every tool reads it, exits 0 and says the run was aborted."""
    from .test_recording_tools import commap

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _world(procs, scenario, endpoint, tmp_path, "--pace", "0.1")
    procs.start("seeker", "seeker", "--connect", endpoint, preexec_fn=_default_sigint)
    procs.start("supporter", "supporter", "--connect", endpoint)
    wait_for_moves(endpoint, "t5", 5)
    os.kill(procs.procs["seeker"].pid, signal.SIGINT)
    assert procs.wait("seeker", 30)[0] == 2
    assert procs.wait("world", 30)[0] == 2
    assert procs.wait("supporter", 30)[0] == 2
    rec = tmp_path / "run.mcap"
    from mcap.reader import make_reader

    with open(rec, "rb") as fh:
        topics = [c.topic for _, c, _ in make_reader(fh).iter_messages()]
    assert topics.count("commap/t5/abort") == 1
    reason = "seeker: stopped by a signal"
    for tool in (["doctor"], ["info"], ["replay", "--verify"]):
        r = commap(*tool, str(rec))
        assert r.returncode == 0, (tool, r.stdout, r.stderr)
        assert "aborted" in r.stdout and reason in r.stdout, (tool, r.stdout)
    r = commap("cat", str(rec))
    assert r.returncode == 0 and f'"reason": "{reason}"' in r.stdout.splitlines()[-1]
    r = commap("export", str(rec), str(tmp_path / "views.mcap"))
    assert r.returncode == 0, r.stderr
    d = diagnose(tmp_path / "views.mcap")
    assert d.ok and d.aborted is not None and d.aborted.endswith(reason), d.problems
