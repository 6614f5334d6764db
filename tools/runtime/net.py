"""The network flags shared by every process, defined once, the Zenoh config they build, and
opening a session with one clear line for every way it can fail.

DESIGN.md §5: the world is a router that listens; robots are clients that connect; multicast
scouting and gossip are off and endpoints always explicit; timestamping is off (it adds 26 B per
message through a router). The settings that let a run survive outages are in docs/protocol.md
("Outages"): the link lease is the peer timeout, so a frozen process or a dead link is not
declared gone before it; a client whose link closed reconnects every ``RECONNECT`` period and
declares its subscribers and token again.
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import re
import socket
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from .errors import BadEndpoint, NetError

if TYPE_CHECKING:  # zenoh is imported when a config is built, not by `commap --help`
    import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
DEFAULT_JOIN_TIMEOUT_S = 60.0
DEFAULT_PEER_TIMEOUT_S = 60.0
ATTEMPT_MS = 1000  # one attempt of a robot to reach its world; it tries again until --join-timeout
RETRY_S = 0.5  # between two attempts
# a client whose link closed tries again after 250 ms, then at most every second
RECONNECT = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}
KEEP_ALIVE = 4  # keep-alive messages per lease (Zenoh's default)
ZENOH_LEASE_MS = 10_000  # Zenoh's default link lease
PROTOCOLS = ("tcp", "tls", "udp", "quic")
MAX_PORT = 65535
_ENDPOINT = re.compile(r"^([a-z]+)/(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):([0-9]{1,5})$")
_ZENOH_WHERE = re.compile(r"\s+at /\S+:\d+\.?")  # Zenoh appends the Rust source location


def check_endpoint(endpoint: str, flag: str) -> str:
    """``<protocol>/<host>:<port>`` with a protocol Zenoh builds in, or :class:`NetError`."""
    m = _ENDPOINT.fullmatch(endpoint)
    if m is None:
        raise BadEndpoint(
            f"{flag} {endpoint!r} is not an endpoint; write <protocol>/<host>:<port>, "
            f"e.g. {DEFAULT_ENDPOINT}"
        )
    proto, _, port = m.groups()
    if proto not in PROTOCOLS:
        raise BadEndpoint(
            f"{flag} {endpoint!r}: protocol {proto!r} is not one of {', '.join(PROTOCOLS)}"
        )
    if not 1 <= int(port) <= MAX_PORT:
        raise BadEndpoint(f"{flag} {endpoint!r}: port {port} is not in 1..{MAX_PORT}")
    return endpoint


def _positive(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not 0 < x < 1e6:
        raise argparse.ArgumentTypeError(f"{text!r} must be more than 0 seconds")
    return x


def add_network_args(p: argparse.ArgumentParser, *, router: bool) -> None:
    if router:
        p.add_argument(
            "--connect",
            action="append",
            default=[],
            help="another Zenoh router to join (repeatable): several runs can share one network",
        )
        p.add_argument(
            "--listen",
            default=DEFAULT_ENDPOINT,
            help=f"endpoint to listen on (default {DEFAULT_ENDPOINT}; "
            "tcp/0.0.0.0:7447 across machines)",
        )
    else:
        p.add_argument(
            "--connect",
            default=DEFAULT_ENDPOINT,
            help=f"the world's endpoint (default {DEFAULT_ENDPOINT})",
        )
    p.add_argument("--config", help="a Zenoh JSON5 config file, applied before the flags")
    p.add_argument(
        "--credentials",
        metavar="DIR",
        help="secure mode: mutual TLS and per-role access control with the files "
        "`commap credentials DIR` made (docs/security.md)",
    )
    p.add_argument(
        "--run-id",
        help="run id (keys live under commap/<run-id>/); a robot without one joins the first "
        "world that says hello to it; the world's default is a new unique id",
    )
    p.add_argument(
        "--join-timeout",
        type=_positive,
        default=DEFAULT_JOIN_TIMEOUT_S,
        help="seconds to wait for the robots" if router else "seconds to wait for a world",
    )
    p.add_argument(
        "--peer-timeout",
        type=_positive,
        default=DEFAULT_PEER_TIMEOUT_S,
        help="seconds a peer may be frozen or cut off before the run ends",
    )


def zenoh_config(args: argparse.Namespace, *, router: bool) -> zenoh.Config:
    """The Zenoh config of one process; :class:`NetError` for a bad file or endpoint."""
    import zenoh

    try:
        conf = zenoh.Config.from_file(args.config) if args.config else zenoh.Config()
    except zenoh.ZError as exn:
        raise NetError(f"--config {args.config}: {zenoh_reason(exn)}") from None
    peer_timeout = float(getattr(args, "peer_timeout", DEFAULT_PEER_TIMEOUT_S))
    creds = getattr(args, "credentials", None)
    if creds:  # the secure mode speaks TLS: tcp/ endpoints become tls/ ones
        from .credentials import tls_endpoint

        if router:
            args.listen = tls_endpoint(args.listen)
            args.connect = [tls_endpoint(e) for e in args.connect]
        else:
            args.connect = tls_endpoint(args.connect)
    conf.insert_json5("mode", json.dumps("router" if router else "client"))
    if router:
        if args.listen is not None:
            conf.insert_json5(
                "listen/endpoints", json.dumps([check_endpoint(args.listen, "--listen")])
            )
        if args.connect:
            eps = [check_endpoint(e, "--connect") for e in args.connect]
            conf.insert_json5("connect/endpoints", json.dumps(eps))
            # the other router may start later: wait for it as long as for the robots
            join_ms = int(float(getattr(args, "join_timeout", DEFAULT_JOIN_TIMEOUT_S)) * 1000)
            conf.insert_json5("connect/timeout_ms", json.dumps(join_ms))
            conf.insert_json5("connect/exit_on_failure", "true")
    else:
        conf.insert_json5(
            "connect/endpoints", json.dumps([check_endpoint(args.connect, "--connect")])
        )
        conf.insert_json5("connect/timeout_ms", json.dumps(ATTEMPT_MS))
        conf.insert_json5("connect/exit_on_failure", "true")
    conf.insert_json5("connect/retry", json.dumps(RECONNECT))
    if conf.get_json("transport/link/tx/lease") == json.dumps(ZENOH_LEASE_MS):
        # the lease is the peer timeout unless a --config file chose its own (docs/protocol.md)
        conf.insert_json5("transport/link/tx/lease", json.dumps(int(peer_timeout * 1000)))
    conf.insert_json5("transport/link/tx/keep_alive", json.dumps(KEEP_ALIVE))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5(
        "timestamping/enabled", json.dumps({"router": False, "peer": False, "client": False})
    )
    if creds:
        from pathlib import Path

        from .credentials import secure, stem

        me = "world" if router else stem(str(args.command), int(getattr(args, "index", 0)))
        secure(conf, Path(creds), me, getattr(args, "team", None))
    return conf


def open_to_its_network(args: argparse.Namespace) -> str | None:
    """The warning line for a world that listens beyond loopback without credentials."""
    if getattr(args, "credentials", None) or args.listen is None:
        return None
    host = args.listen.split("/", 1)[-1].rsplit(":", 1)[0].strip("[]")
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = host == "localhost"
    if loopback:
        return None
    return (
        f"commap world: warning: listening on {args.listen} without --credentials: anyone who "
        "reaches this address can read and disturb the run (docs/security.md)"
    )


def zenoh_reason(exn: BaseException) -> str:
    """Zenoh's message without the Rust source locations it carries."""
    return _ZENOH_WHERE.sub("", str(exn)).strip().rstrip(".")


def open_router(conf: zenoh.Config, listen: str, connect: list[str] | None = None) -> zenoh.Session:
    """Open the world's session (it listens on ``listen`` and joins the routers ``connect``), or
    :class:`NetError` saying why not."""
    import zenoh

    try:
        return zenoh.open(conf)
    except zenoh.ZError as exn:
        why = zenoh_reason(exn)
        if "already in use" in why:
            raise NetError(
                f"cannot listen on {listen}: the address is already in use (another world?); "
                "choose a free port with --listen"
            ) from None
        if "assign requested address" in why or "lookup" in why or "socket address" in why:
            raise NetError(
                f"cannot listen on {listen}: not an address of this machine; give one of its "
                "addresses (or 0.0.0.0) with --listen"
            ) from None
        if "Unable to connect" in why:
            raise NetError(
                f"no router reachable at {', '.join(connect or [])} within --join-timeout; "
                "start that world first or fix --connect"
            ) from None
        raise NetError(f"cannot open the Zenoh session on {listen}: {why}") from None


def connect_client(
    conf: zenoh.Config,
    role: str,
    endpoint: str,
    timeout_s: float,
    say: Callable[[str], None] | None = None,
) -> zenoh.Session:
    """Connect to the world at ``endpoint``, trying again until ``timeout_s`` has passed.

    The first failed attempt is said once (``say``); after ``timeout_s``, :class:`NetError`."""
    import zenoh

    say = say or (lambda line: print(line, file=sys.stderr, flush=True))
    deadline = time.monotonic() + timeout_s
    told = False
    while True:
        try:
            return zenoh.open(conf)
        except zenoh.ZError as exn:
            why = zenoh_reason(exn)
            if "Unable to connect" not in why:
                raise NetError(f"cannot open the Zenoh session to {endpoint}: {why}") from None
        if time.monotonic() + RETRY_S >= deadline:
            raise NetError(
                f"no world reachable at {endpoint} within {timeout_s:.0f} s; start `commap world "
                f"--listen {endpoint}` or fix --connect"
            )
        if not told:
            say(
                f"commap {role}: no world at {endpoint} yet; trying again for up to "
                f"{timeout_s:.0f} s (--join-timeout)"
            )
            told = True
        time.sleep(RETRY_S)


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago (for the demo and the tests)."""
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])
