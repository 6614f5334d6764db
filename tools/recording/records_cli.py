"""``commap list``, ``get``, ``du``: an MCAP file's records (:mod:`tools.recording.records`).

The ``mcap`` CLI's names: ``list chunks|schemas|channels|attachments|metadata``, ``get
attachment --name N [-o FILE]``, ``get metadata --name N``, ``du``. Exit codes as the other
recording commands: 1 a file that cannot be read, 64 a usage error (an attachment that is not
there, an output that exists, the bytes of an attachment sent to a terminal).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from ..cliutil import UsageError, add_force_arg, check_output, command
from .cli import _guarded

KINDS = ("chunks", "schemas", "channels", "attachments", "metadata")
FILE_HELP = "an MCAP file (any: a commap recording or not, cut short or damaged)"


def table(rows: list[dict[str, Any]]) -> list[str]:
    """Rows as aligned columns, each as wide as its widest cell (numbers to the right)."""
    if not rows:
        return ["(none)"]
    cols = list(rows[0])
    cells = [[_cell(r[c]) for c in cols] for r in rows]
    widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(cols)]
    right = [all(isinstance(r[c], int | float) for r in rows) for c in cols]

    def line(values: list[str]) -> str:
        return "  ".join(
            v.rjust(w) if r else v.ljust(w) for v, w, r in zip(values, widths, right, strict=True)
        ).rstrip()

    return [line(cols), *(line(row) for row in cells)]


def _cell(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, list):
        return ", ".join(map(str, v))
    if isinstance(v, float):
        return f"{v:.1%}"
    return str(v)


def _warn(name: str, sc: Any) -> None:
    for p in sc.problems:
        print(f"commap {name}: warning: {sc.path}: damaged: {p}", file=sys.stderr)
    if not sc.complete:
        print(f"commap {name}: warning: {sc.path}: not finished: {sc.stop}", file=sys.stderr)


@_guarded("list")
def cmd_list(args: argparse.Namespace) -> int:
    from .records import listing, read

    sc = read(args.file)
    rows = listing(sc, args.kind)
    _warn("list", sc)
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        print("\n".join(table(rows)))
    return 0


@_guarded("get")
def cmd_get(args: argparse.Namespace) -> int:
    from .records import attachment, metadata, read

    if args.what == "metadata":
        print(json.dumps(metadata(read(args.file), args.name), indent=1, sort_keys=True))
        return 0
    if args.output is None and sys.stdout.isatty():
        raise UsageError(
            "the attachment's bytes would go to a terminal; give -o FILE, or redirect stdout"
        )
    check_output(args.output, args.force, inputs=[args.file])
    data = attachment(read(args.file), args.name)
    if args.output is None:
        sys.stdout.flush()
        sys.stdout.buffer.write(data)
        return 0
    with open(args.output, "wb" if args.force else "xb") as fh:
        fh.write(data)
    print(f"{args.output}: {len(data)} B, attachment {args.name!r} of {args.file}", file=sys.stderr)
    return 0


@_guarded("du")
def cmd_du(args: argparse.Namespace) -> int:
    from .records import du, read

    sc = read(args.file)
    d = du(sc)
    _warn("du", sc)
    if args.json:
        print(json.dumps(d, indent=1))
        return 0
    stored, raw = d["chunk_bytes_stored"], d["chunk_bytes_uncompressed"]
    print(
        f"{args.file}: {d['file_bytes']} B on disk; {d['chunks']} chunks hold {raw} B of "
        f"records in {stored} B"
    )
    print("\nmessage payloads by topic (share: of every message's payload bytes):")
    rows = [
        {
            "topic": t["topic"],
            "messages": t["messages"],
            "bytes": t["bytes"],
            "share": t["share"],
            "mean bytes": round(t["bytes"] / t["messages"]) if t["messages"] else 0,
        }
        for t in d["topics"]
    ]
    print("\n".join(table(rows)))
    print("\nbytes by record kind (uncompressed content):")
    print("\n".join(table([{"kind": k, "bytes": v} for k, v in d["kinds"].items()])))
    return 0


def register(sub: Any) -> None:
    p = command(sub, "list", "list an MCAP file's chunks, schemas, channels, attachments, metadata")
    p.add_argument("kind", choices=KINDS, help="which records")
    p.add_argument("file", help=FILE_HELP)
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.set_defaults(func=cmd_list)

    g = command(sub, "get", "get one record of an MCAP file: an attachment's bytes, a metadata")
    g.add_argument("what", choices=("attachment", "metadata"), help="which kind of record")
    g.add_argument("file", help=FILE_HELP)
    g.add_argument(
        "-n", "--name", required=True, help="its name (the true map: truth.npy; commap, summary)"
    )
    g.add_argument(
        "-o", "--output", metavar="FILE", help="write an attachment here (default: stdout)"
    )
    add_force_arg(g)
    g.set_defaults(func=cmd_get)

    d = command(sub, "du", "bytes per topic and per record kind (the mcap CLI's du)")
    d.add_argument("file", help=FILE_HELP)
    d.add_argument("--json", action="store_true", help="print the figures as JSON")
    d.set_defaults(func=cmd_du)
