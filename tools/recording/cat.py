"""``commap cat``: every recorded message decoded, as one JSON object per line (for jq).

Each object: ``index`` (position in the file), ``tick`` (null for the Hello, End and Reports),
``topic`` (the Zenoh key), ``log_time`` (ns), ``type``, ``bytes`` (payload length), ``bits``
(bits before padding: ``n_θ`` for an Abstraction, the Path's bits, 8 × bytes for a msgpack or
JSON message) and ``fields`` (the decoded message). An Abstraction is decoded with the Seeker's
knowledge at its tick (:class:`protocol.link.SeekerModel`): θ, its template, the levels, their
values and the map cells of each block sent. ``--raw`` prints the bytes in hex instead and needs
only a readable MCAP file (a damaged one too: its first line is then ``{"damaged": [...]}``).
"""

from __future__ import annotations

import dataclasses
import fnmatch
import json
from collections.abc import Container, Iterator
from typing import Any

from mcap.records import Metadata

from protocol import control
from protocol.codebook import codebook_to_dict
from protocol.errors import DecodeError
from protocol.grid import MOVE_NAMES
from protocol.quantize import dequantize

from .grouping import ticks
from .info import LinkTick, decode_run
from .mcapio import McapFileError, scan
from .model import Msg, Recording, RecordingError, messages_of


def matches(topic: str, suffix: str, patterns: list[str] | None) -> bool:
    """A topic is selected by its key or its suffix under ``commap/<run>/`` (shell patterns)."""
    if not patterns:
        return True
    return any(fnmatch.fnmatchcase(topic, p) or fnmatch.fnmatchcase(suffix, p) for p in patterns)


def _cells(flat: Any, cols: int) -> list[list[int]]:
    return [[int(j) // cols, int(j) % cols] for j in flat]


def _sim_fields(m: Any) -> tuple[str, dict[str, Any]]:
    kind = type(m).__name__.lower()
    if isinstance(m, control.Hello):
        config = {
            f.name: getattr(m.config, f.name)
            for f in dataclasses.fields(m.config)
            if f.name != "codebook"
        }
        cb = codebook_to_dict(m.config.codebook)
        config["codebook"] = {
            "window": cb["window"],
            "templates": [t["name"] for t in cb["templates"]],
        }
        return kind, {"run": m.run_id, "role": m.role, "version": m.version, "config": config}
    doc = {f.name: getattr(m, f.name) for f in dataclasses.fields(m)}
    if isinstance(m, control.Move):
        doc["name"] = MOVE_NAMES[m.move]
    return kind, doc


def _link_fields(rec: Recording, m: Msg, lt: LinkTick) -> tuple[str, dict[str, Any], int]:
    cols = rec.config.shape[1]
    if m.suffix == "path" and lt.path is not None:
        moves = [MOVE_NAMES[mv] for mv in lt.path.moves]
        return "path", {"start": list(lt.path.start), "moves": moves}, lt.path_bits
    got = lt.received
    assert got is not None
    names = [t.name for t in rec.config.active_codebook.templates]
    doc = {
        "theta": got.theta,
        "template": names[got.theta],
        "k": len(got.levels),
        "levels": list(got.levels),
        "values": [round(float(v), 6) for v in dequantize(got.levels, rec.config.n_m)],
        "blocks": [_cells(b, cols) for b in got.blocks],
    }
    return "abstraction", doc, got.bits


def lines(
    rec: Recording, topics: list[str] | None = None, span: Container[int] | None = None
) -> Iterator[dict[str, Any]]:
    """The decoded messages of ``rec`` in file order (module docstring); ``span``: only the
    messages of these ticks (``--ticks A:B``)."""
    run = ticks(rec)
    link = {lt.tick: lt for lt in decode_run(rec, run).link}
    for m in rec.messages:
        if not matches(m.topic, m.suffix, topics):
            continue
        tick = run.tick_of.get(m.index)
        if span is not None and (tick is None or tick not in span):
            continue
        bits = 8 * len(m.data)
        fault = rec.faults.get(m.index)
        if fault is not None:  # a message left out of the run: its bytes and what was wrong
            kind, fields = "fault", {"error": fault.what, "hex": m.data.hex()}
            tick = fault.tick if tick is None else tick
        elif m.suffix in ("path", "abstraction") and tick is not None and tick in link:
            kind, fields, bits = _link_fields(rec, m, link[tick])
        elif m.suffix:
            try:
                kind, fields = _sim_fields(control.decode(m.data))
            except DecodeError as exn:
                f = rec.fault(m, tick, f"undecodable bytes: {exn}")
                kind, fields = "fault", {"error": f.what, "hex": m.data.hex()}
        elif m.encoding == "json":
            kind, fields = "json", json.loads(m.data)
        else:
            kind, fields = "bytes", {"hex": m.data.hex()}
        yield {
            "index": m.index,
            "tick": tick,
            "topic": m.topic,
            "log_time": m.log_time,
            "type": kind,
            "bytes": len(m.data),
            "bits": bits,
            "fields": fields,
        }


def raw_lines(path: str, topics: list[str] | None = None) -> Iterator[dict[str, Any]]:
    """The messages of any readable MCAP file with their bytes in hex (no decoding)."""
    try:
        sc = scan(path)
    except McapFileError as exn:
        raise RecordingError(str(exn)) from None
    if sc.damaged:  # --raw shows a damaged file, saying so first
        yield {"damaged": sc.problems}
    run_id = next(
        (md.metadata.get("run_id", "") for md in sc.of(Metadata) if md.name == "commap"), ""
    )
    msgs, _ = messages_of(sc, sc.path, run_id)
    for m in msgs:
        if matches(m.topic, m.suffix, topics):
            yield {
                "index": m.index,
                "topic": m.topic,
                "log_time": m.log_time,
                "encoding": m.encoding,
                "bytes": len(m.data),
                "hex": m.data.hex(),
            }
