"""``commap cat``: every recorded message decoded, as one JSON object per line (for jq).

Each object: ``index`` (position in the file), ``tick`` (null for the Hello, End and Reports),
``topic`` (the Zenoh key), ``log_time`` (ns), ``type``, ``bytes`` (payload length), ``bits``
(bits before padding: ``n_θ`` for an Abstraction, the Path's bits, 8 × bytes for a msgpack or
JSON message) and ``fields`` (the decoded message). An Abstraction is decoded with the Seeker's
knowledge at its tick (:class:`protocol.link.SeekerModel`): θ, its template, the levels, their
values and the map cells of each block sent. ``--raw`` prints the bytes in hex instead and needs
only a readable MCAP file (a damaged one too: its first line is then ``{"damaged": [...]}``).

Selections (:mod:`tools.recording.selection`): ``--topics``, ``--ticks A:B``, ``--start`` /
``--end`` (log times) and ``--limit N`` (the first N selected messages) apply in both forms.
Without decoding the run, a message's tick is the one its bytes name (:func:`file_ticks`: a
Sense or a Move carries its tick (the End, Abort, Hellos and Reports have none, as in
the decoded form); a Path or an Abstraction is of the tick of the
Seeker's last Sense before it, as the world records them); ``--raw`` lines carry it as
``tick`` and ``--raw --ticks`` selects by it, so a damaged file can be cut by tick too. A
filtered copy that is not a whole run (``Recording.partial``) is decoded message by message the
same way: an Abstraction's θ and template, its levels only with the Seeker's knowledge of every
earlier tick (``"levels": null``).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Container, Iterable, Iterator
from typing import Any

from mcap.records import Metadata

from protocol import control
from protocol.bits import BitReader
from protocol.codebook import codebook_to_dict
from protocol.errors import DecodeError, ProtocolError
from protocol.grid import MOVE_NAMES
from protocol.messages import decode_path
from protocol.quantize import dequantize

from .grouping import ticks
from .info import LinkTick, decode_run
from .mcapio import McapFileError, scan
from .model import Msg, Recording, RecordingError, messages_of
from .selection import TimeBound, TimeRange, matches, time_range

__all__ = ["file_ticks", "limited", "lines", "raw_lines"]
TICKED = ("sense/", "move")  # the lockstep messages whose bytes name their tick


def file_ticks(msgs: Iterable[Msg]) -> dict[int, int]:
    """The tick of each message as its bytes and the file order say (module docstring), by
    message index; a message whose bytes do not decode, or of no tick, is absent."""
    out: dict[int, int] = {}
    current: int | None = None
    for m in msgs:
        if m.suffix.startswith(TICKED):
            try:
                tick = getattr(control.decode(m.data), "tick", None)
            except ProtocolError:
                continue
            if isinstance(tick, int):
                out[m.index] = tick
                if m.suffix == "sense/seeker":
                    current = tick
        elif m.suffix in ("path", "abstraction") and current is not None:
            out[m.index] = current
    return out


def limited(docs: Iterator[dict[str, Any]], limit: int | None) -> Iterator[dict[str, Any]]:
    """The first ``limit`` message lines (a ``damaged`` line first does not count)."""
    if limit is None:
        yield from docs
        return
    n = 0
    for doc in docs:
        if n >= limit:
            return
        yield doc
        n += "index" in doc


def _alone(rec: Recording, m: Msg) -> tuple[str, dict[str, Any], int]:
    """A message decoded on its own (a partial copy: no run to decode it in)."""
    bits = 8 * len(m.data)
    try:
        if m.suffix == "path":
            p = decode_path(m.data, rec.config.shape)
            return "path", {"start": list(p.start), "moves": [MOVE_NAMES[v] for v in p.moves]}, bits
        if m.suffix == "abstraction":
            cb = rec.config.active_codebook
            theta = BitReader(m.data).read(cb.index_bits)
            names = [t.name for t in cb.templates]
            doc = {
                "theta": theta,
                "template": names[theta] if theta < len(names) else None,
                "levels": None,  # k_θ needs the Seeker's knowledge: every earlier tick
                "hex": m.data.hex(),
            }
            return "abstraction", doc, bits
        if m.suffix:
            kind, fields = _sim_fields(control.decode(m.data))
            return kind, fields, bits
    except (ProtocolError, ValueError) as exn:
        return "fault", {"error": f"undecodable bytes: {exn}", "hex": m.data.hex()}, bits
    if m.encoding == "json":
        return "json", json.loads(m.data), bits
    return "bytes", {"hex": m.data.hex()}, bits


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
    rec: Recording,
    topics: list[str] | None = None,
    span: Container[int] | None = None,
    times: TimeRange | None = None,
) -> Iterator[dict[str, Any]]:
    """The decoded messages of ``rec`` in file order (module docstring); ``span``: only the
    messages of these ticks (``--ticks A:B``); ``times``: of these log times."""
    if rec.partial:
        tick_of = file_ticks(rec.messages)
        for m in rec.messages:
            tick = tick_of.get(m.index)
            if not _wanted(m, tick, topics, span, times):
                continue
            kind, fields, bits = _alone(rec, m)
            yield _line(m, tick, kind, fields, bits)
        return
    run = ticks(rec)
    link = {lt.tick: lt for lt in decode_run(rec, run).link}
    for m in rec.messages:
        tick = run.tick_of.get(m.index)
        if not _wanted(m, tick, topics, span, times):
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
        yield _line(m, tick, kind, fields, bits)


def _wanted(
    m: Msg,
    tick: int | None,
    topics: list[str] | None,
    span: Container[int] | None,
    times: TimeRange | None,
) -> bool:
    if not matches(m.topic, m.suffix, topics):
        return False
    if times is not None and m.log_time not in times:
        return False
    return span is None or (tick is not None and tick in span)


def _line(m: Msg, tick: int | None, kind: str, fields: dict[str, Any], bits: int) -> dict[str, Any]:
    return {
        "index": m.index,
        "tick": tick,
        "topic": m.topic,
        "log_time": m.log_time,
        "type": kind,
        "bytes": len(m.data),
        "bits": bits,
        "fields": fields,
    }


def raw_lines(
    path: str,
    topics: list[str] | None = None,
    span: Container[int] | None = None,
    start: TimeBound | None = None,
    end: TimeBound | None = None,
) -> Iterator[dict[str, Any]]:
    """The messages of any readable MCAP file with their bytes in hex (no decoding but of the
    ticks their bytes name: :func:`file_ticks`); ``start``/``end``: log times."""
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
    tick_of = file_ticks(msgs)
    times = time_range(start, end, min((m.log_time for m in msgs), default=0))
    for m in msgs:
        tick = tick_of.get(m.index)
        if _wanted(m, tick, topics, span, times):
            yield {
                "index": m.index,
                "tick": tick,
                "topic": m.topic,
                "log_time": m.log_time,
                "encoding": m.encoding,
                "bytes": len(m.data),
                "hex": m.data.hex(),
            }
