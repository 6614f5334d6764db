"""``commap credentials DIR``: the files of the secure mode (docs/security.md)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..cliutil import UsageError, command


def cmd_credentials(args: argparse.Namespace) -> int:
    from .credentials import create, default_hosts, file_names

    taken = [n for n in file_names(args.seekers, args.supporters) if (Path(args.dir) / n).exists()]
    if taken:  # an output that exists: a usage error (64), as in every command
        raise UsageError(
            f"{args.dir} already holds {', '.join(taken)}; give an empty directory "
            "(credentials are never overwritten)"
        )
    hosts = args.host or default_hosts()
    written = create(Path(args.dir), hosts, args.seekers, args.supporters)
    print(f"credentials in {args.dir}: " + ", ".join(p.name for p in written))
    print(f"  the world's certificate is valid for: {', '.join(hosts)}")
    print("  give each machine ca.pem and its role's .pem and .key; keep ca.key off the robots")
    return 0


def register_credentials_command(sub: Any) -> None:
    c = command(sub, "credentials", "make a CA and one certificate per robot for the secure mode")
    c.add_argument("dir", help="an empty or new directory")
    c.add_argument(
        "--host",
        action="append",
        help="a name or address robots reach the world by (repeatable; default: localhost, "
        "127.0.0.1 and this machine's name)",
    )
    for role in ("seekers", "supporters"):
        c.add_argument(
            f"--{role}",
            type=int,
            default=1,
            choices=range(1, 17),
            metavar="N",
            help=f"{role} of the team (1 to 16; one certificate each; default 1)",
        )
    c.set_defaults(func=cmd_credentials)
