"""The network flags shared by every process, defined once, and the Zenoh config they build.

DESIGN.md §5: the world is a router that listens; robots are clients that connect (with a
connect timeout, so start order does not matter); multicast scouting and gossip are off and
endpoints always explicit; timestamping is off (it adds 26 B per message through a router).
"""

from __future__ import annotations

import argparse
import json
import socket
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # zenoh is imported when a config is built, not by `commap --help`
    import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
CONNECT_TIMEOUT_MS = 10_000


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
            help="endpoint to listen on (tcp/0.0.0.0:7447 across machines)",
        )
    else:
        p.add_argument(
            "--connect",
            default=DEFAULT_ENDPOINT,
            help="the world's endpoint",
        )
    p.add_argument("--config", help="a Zenoh JSON5 config file, applied before the flags")
    p.add_argument(
        "--run-id",
        help="run id (keys live under commap/<run-id>/); a robot without one joins the first "
        "world that says hello to it; the world's default is a new unique id",
    )


def zenoh_config(args: argparse.Namespace, *, router: bool) -> zenoh.Config:
    import zenoh

    conf = zenoh.Config.from_file(args.config) if args.config else zenoh.Config()
    conf.insert_json5("mode", json.dumps("router" if router else "client"))
    if router:
        conf.insert_json5("listen/endpoints", json.dumps([args.listen]))
        if args.connect:
            conf.insert_json5("connect/endpoints", json.dumps(list(args.connect)))
    else:
        conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
        conf.insert_json5("connect/timeout_ms", json.dumps(CONNECT_TIMEOUT_MS))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5(
        "timestamping/enabled", json.dumps({"router": False, "peer": False, "client": False})
    )
    return conf


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago (for the demo and the tests)."""
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])
