"""The secure mode: credentials, strangers refused, each role held to its own keys.

A rogue client holding the Seeker's credentials tries every key it must not use while a secure
run goes on (publishing an abstraction, a fly, an end, a Sense, a hello; impersonating the Supporter's
hello queryable and liveliness token; reading the Supporter's true-map window): the run still
completes with the bytes of an in-process run, and the rogue reads nothing it may not.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
import zenoh

from protocol import control
from tools.experiments.inprocess import run_episode
from tools.runtime.credentials import access_control, create
from tools.runtime.net import NetError, connect_client, free_port, zenoh_config
from world.scenario import load_scenario

from .procs import SMALL_SCENARIO, Procs
from .test_faults import commap

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def creds(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("creds")
    create(d, ["localhost", "127.0.0.1"])
    return d


def test_credentials_are_never_overwritten(creds: Path) -> None:
    code, out = commap("credentials", str(creds))
    assert code == 64  # an output that exists: a usage error, as in every command (issue 24)
    assert out == (
        f"commap credentials: error: {creds} already holds ca.pem, ca.key, world.pem, world.key, "
        "seeker.pem, seeker.key, supporter.pem, supporter.key; give an empty directory "
        "(credentials are never overwritten)"
    )
    assert oct((creds / "seeker.key").stat().st_mode)[-3:] == "600"


def test_rules_give_each_role_its_own_keys() -> None:
    acl = access_control()
    assert acl["default_permission"] == "deny" and acl["enabled"]
    puts = {
        r["id"].split("-")[0]: r["key_exprs"]
        for r in acl["rules"]
        if r["messages"] == ["put"] and r["flows"] == ["ingress"]
    }
    assert puts == {
        "seeker": ["commap/*/path", "commap/*/move", "commap/*/abort", "commap/*/report/seeker"],
        "supporter": [
            "commap/*/abstraction",
            "commap/*/fly",
            "commap/*/abort",
            "commap/*/report/supporter",
        ],
    }
    assert {s["id"]: s["cert_common_names"] for s in acl["subjects"]} == {
        "seeker": ["commap-seeker"],
        "supporter": ["commap-supporter"],
    }


def _client(endpoint: str, role: str, creds: Path | None) -> zenoh.Config:
    args = SimpleNamespace(
        config=None,
        connect=endpoint,
        credentials=str(creds) if creds else None,
        command=role,
        peer_timeout=60.0,
    )
    return zenoh_config(args, router=False)  # type: ignore[arg-type]


def test_a_secure_run_holds_against_a_rogue(procs: Procs, creds: Path, tmp_path: Path) -> None:
    scenario = tmp_path / "small.toml"  # the scout route: the world takes the Supporter's flies
    scout = 'route = "scout"\nt_max = 16\n'
    scenario.write_text(SMALL_SCENARIO.replace('route = "DDDDDDDDRRRRRRRR"\n', scout))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    secure = ("--credentials", str(creds))
    procs.start(
        "world",
        "world",
        "--scenario",
        str(scenario),
        "--listen",
        endpoint,
        "--run-id",
        "s1",
        "--record",
        str(tmp_path / "s1.mcap"),
        "--summary",
        str(tmp_path / "s1.json"),
        "--pace",
        "0.05",
        *secure,
    )
    tls = "tls/" + endpoint.removeprefix("tcp/")
    # the world waits for its robots (60 s): strangers and the rogue come first, the robots
    # after, so every refusal below is the world's, never a world that has already ended

    # a stranger cannot connect: not in plain TCP, not in TLS without a certificate of the CA
    with pytest.raises(NetError, match="no world reachable"):
        connect_client(_client(endpoint, "seeker", None), "rogue", endpoint, 3, lambda _: None)
    stranger = _client(tls, "seeker", None)
    stranger.insert_json5(
        "transport/link/tls/root_ca_certificate", json.dumps(str(creds / "ca.pem"))
    )
    with pytest.raises(NetError, match="no world reachable"):
        connect_client(stranger, "rogue", tls, 3, lambda _: None)
    assert procs.procs["world"].poll() is None, procs.wait("world")

    # the Seeker's credentials: every forbidden key, from before the robots join to the run's end
    seen: list[bytes] = []
    with connect_client(_client(endpoint, "seeker", creds), "rogue", tls, 30) as s:
        sub = s.declare_subscriber(
            "commap/s1/sense/supporter", lambda x: seen.append(x.payload.to_bytes())
        )
        token = s.liveliness().declare_token("commap/s1/alive/supporter")
        queryable = s.declare_queryable(
            "commap/s1/hello/supporter", lambda q: q.reply(str(q.key_expr), b"ok")
        )
        end = control.encode(control.End(0, True, 1, 0.0))
        procs.start("seeker", "seeker", "--connect", endpoint, *secure)
        procs.start("supporter", "supporter", "--connect", endpoint, *secure)
        stop = time.monotonic() + 120  # the run takes seconds; a hung one fails below
        while time.monotonic() < stop and procs.procs["world"].poll() is None:
            s.put("commap/s1/abstraction", b"\x00\x01")
            s.put(
                "commap/s1/fly", control.encode(control.Fly(1, (0, 0)))
            )  # only the Supporter flies
            s.put("commap/s1/end", end)
            s.put("commap/s1/sense/seeker", b"\xc1")
            s.put("commap/s1/sense/supporter", b"\xc1")
            s.put("commap/s1/hello/seeker", b"\xc1")
            s.put("commap/s1/report/supporter", b"\xc1")
            time.sleep(0.05)
        queryable.undeclare()
        token.undeclare()
        sub.undeclare()
    for name in ("world", "seeker", "supporter"):
        code, out = procs.wait(name)
        assert code == 0, f"{name}: {out}"
    # the Supporter's window reached only the Supporter (the rogue sees its own puts, locally)
    assert seen and set(seen) == {b"\xc1"}
    got = json.loads((tmp_path / "s1.json").read_text())
    ref = run_episode(load_scenario(scenario), "as")
    assert got["payloads"] == [p.hex() for p in ref.payloads]
    assert [tuple(c) for c in got["trail"]] == ref.trail and got["cost"] == ref.cost


def test_an_open_world_on_its_network_warns(tmp_path: Path) -> None:
    scenario = tmp_path / "small.toml"
    scenario.write_text(SMALL_SCENARIO)
    port = free_port("0.0.0.0")
    code, out = commap(
        "world",
        "--scenario",
        str(scenario),
        "--listen",
        f"tcp/0.0.0.0:{port}",
        "--join-timeout",
        "1",
        "--record",
        str(tmp_path / "run.mcap"),  # not the user's runs/
    )
    assert code == 1
    assert out.splitlines()[0] == (
        f"commap world: warning: listening on tcp/0.0.0.0:{port} without --credentials: anyone "
        "who reaches this address can read and disturb the run (docs/security.md)"
    )
