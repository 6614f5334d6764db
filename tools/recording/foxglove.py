"""Foxglove views of a run (DESIGN.md §6): JSON ``foxglove.Grid`` and ``foxglove.PosesInFrame``.

``commap export RUN.mcap OUT.mcap`` copies every record of a recording (the live recorder is
left as it is) and adds channels a stock Foxglove opens with no plugin:

=========================  =====================  =============================================
topic                      schema                 one message
=========================  =====================  =============================================
/viz/true_map              foxglove.Grid          at the first message: the true map
/viz/estimate              foxglove.Grid          per tick: the Seeker's estimate after it
/viz/trail                 foxglove.PosesInFrame  per tick: the cells traversed so far
/viz/plan                  foxglove.PosesInFrame  per tick: the Seeker's current plan
/viz/supporter_route       foxglove.PosesInFrame  at the first message: the Supporter's route
/viz/supporter             foxglove.PosesInFrame  per tick while it flies: its route so far
=========================  =====================  =============================================

Frame ``map``: x to the right along columns, y up, one cell = 1 m, so map cell (row r, col c) has
its centre at ``(c + 0.5, rows - r - 0.5)``; grid data start at the bottom row, as the schema
says. Each grid cell carries ``occupancy`` (float32) and ``red green blue alpha`` (uint8, a grey
level: white free, black blocked) for the panel's "RGBA fields" colour mode. The schemas are the
published JSON Schemas, shipped in ``tools/recording/data/foxglove/`` (schema name = their title,
encoding ``jsonschema``, message encoding ``json``).
"""

from __future__ import annotations

import base64
import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from mcap.records import Message

from .grouping import supporter_cells, ticks
from .info import decode_run
from .mcapio import RecordWriter
from .model import Recording
from .replay import replay_steps

Cell = tuple[int, int]
FRAME = "map"
GRID, POSES = "foxglove.Grid", "foxglove.PosesInFrame"
SCHEMA_FILES = {GRID: "Grid.json", POSES: "PosesInFrame.json"}
FLOAT32, UINT8 = 7, 1  # foxglove.NumericType
_CELL = np.dtype(
    [("occupancy", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1"), ("alpha", "u1")]
)
TOPICS = {
    "/viz/true_map": GRID,
    "/viz/estimate": GRID,
    "/viz/trail": POSES,
    "/viz/plan": POSES,
    "/viz/supporter_route": POSES,
    "/viz/supporter": POSES,
}


def schema(name: str) -> bytes:
    """The published JSON Schema of ``name`` (``foxglove.Grid`` or ``foxglove.PosesInFrame``)."""
    return (
        resources.files("tools.recording")
        .joinpath(f"data/foxglove/{SCHEMA_FILES[name]}")
        .read_bytes()
    )


def _time(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _pose(x: float, y: float) -> dict[str, Any]:
    return {
        "position": {"x": x, "y": y, "z": 0.0},
        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
    }


def grid(x: npt.ArrayLike, log_time: int) -> dict[str, Any]:
    """A ``foxglove.Grid`` of a map (rows × cols, values in [0, 1], row 0 at the top)."""
    a = np.asarray(x, dtype=np.float64)
    rows, cols = a.shape
    cells = np.zeros((rows, cols), dtype=_CELL)
    flipped = np.nan_to_num(a[::-1], nan=0.5)  # the bottom row first, as the schema says
    grey = np.rint(255 * (1.0 - np.clip(flipped, 0.0, 1.0))).astype(np.uint8)
    cells["occupancy"] = flipped
    cells["red"] = cells["green"] = cells["blue"] = grey
    cells["alpha"] = 255
    fields = [
        ("occupancy", 0, FLOAT32),
        ("red", 4, UINT8),
        ("green", 5, UINT8),
        ("blue", 6, UINT8),
        ("alpha", 7, UINT8),
    ]
    return {
        "timestamp": _time(log_time),
        "frame_id": FRAME,
        "pose": _pose(0.0, 0.0),
        "column_count": cols,
        "cell_size": {"x": 1.0, "y": 1.0},
        "row_stride": cols * _CELL.itemsize,
        "cell_stride": _CELL.itemsize,
        "fields": [{"name": n, "offset": o, "type": t} for n, o, t in fields],
        "data": base64.b64encode(cells.tobytes()).decode("ascii"),
    }


def poses(cells: list[Cell], rows: int, log_time: int) -> dict[str, Any]:
    """A ``foxglove.PosesInFrame`` through the centres of ``cells`` on a map of ``rows`` rows."""
    return {
        "timestamp": _time(log_time),
        "frame_id": FRAME,
        "poses": [_pose(c + 0.5, rows - r - 0.5) for r, c in cells],
    }


@dataclass(frozen=True, slots=True)
class Exported:
    path: Path
    copied: int  # messages of the recording
    added: dict[str, int]  # messages per view topic


def views(
    rec: Recording, progress: Callable[[Iterator[Any], int], Iterator[Any]] | None = None
) -> list[tuple[str, int, dict[str, Any]]]:
    """Every view message of ``rec``: (topic, log time, JSON document), in time order;
    ``progress`` wraps the replay of the ticks (a progress bar)."""
    cfg, rows = rec.config, rec.config.shape[0]
    run = ticks(rec)
    t0 = rec.messages[0].log_time if rec.messages else 0
    out = [("/viz/true_map", t0, grid(rec.truth, t0))]
    if cfg.mode != "u":
        out.append(("/viz/supporter_route", t0, poses(supporter_cells(rec, run), rows, t0)))
    trail = decode_run(rec, run).trail
    cells = supporter_cells(rec, run)
    wrap = progress or (lambda it, n: it)
    for t, step in wrap(replay_steps(rec, run), len(run.ticks)):
        at = (t.move_msg or t.seeker_msg).log_time
        out.append(("/viz/estimate", at, grid(step.estimate.reshape(cfg.shape), at)))
        out.append(("/viz/trail", at, poses(trail[: t.tick + 2], rows, at)))
        out.append(("/viz/plan", at, poses(step.plan, rows, at)))
        if run.helped(cfg, t.tick):
            flown = cells[: t.tick + 1]
            out.append(("/viz/supporter", at, poses(flown, rows, at)))
    return out


def export(
    rec: Recording,
    target: str | Path,
    overwrite: bool = False,
    progress: Callable[[Iterator[Any], int], Iterator[Any]] | None = None,
) -> Exported:
    """Copy ``rec`` into ``target`` with the view channels added (module docstring); the copy
    is chunked and zstd-compressed like a live recording. ``progress`` wraps the view messages."""
    w = RecordWriter(target, rec.scan.header, overwrite)
    try:
        msgs = []
        for loc in rec.scan.records[1:]:
            if isinstance(loc.record, Message):
                msgs.append(loc.record)
            else:
                w.copy(loc.record)
        ids = {
            name: w.writer.register_schema(name, "jsonschema", schema(name))
            for name in SCHEMA_FILES
        }
        chans = {topic: w.channel(topic, "json", ids[kind]) for topic, kind in TOPICS.items()}
        added = dict.fromkeys(TOPICS, 0)
        viz = views(rec, progress)
        merged = sorted(
            [(m.log_time, 0, i) for i, m in enumerate(msgs)]
            + [(t, 1, i) for i, (_, t, _) in enumerate(viz)]
        )
        for _, kind, i in merged:
            if kind == 0:
                w.copy(msgs[i])
            else:
                topic, t, doc = viz[i]
                data = json.dumps(doc, separators=(",", ":")).encode()
                w.writer.add_message(chans[topic], t, data, t, added[topic])
                added[topic] += 1
    except BaseException:
        w.abandon()
        raise
    w.finish()
    return Exported(Path(target), len(msgs), {k: v for k, v in added.items() if v})
