"""Foxglove views of a run (DESIGN.md §6): JSON messages with Foxglove's published schemas.

One rendering of :mod:`tools.recording.views`, used by ``commap export RUN.mcap OUT.mcap`` (added
to a copy of the recording) and by the live server (:mod:`tools.recording.live`: ``commap world
--foxglove``, ``commap replay --foxglove``), which sends these very documents:

=========================  =====================  =============================================
topic                      schema                 one message
=========================  =====================  =============================================
/viz/true_map              foxglove.Grid          at the first message: the true map
/viz/supporter_route       foxglove.PosesInFrame  at the first message: the Supporter's route
/viz/estimate              foxglove.Grid          per tick: the Seeker's estimate after it
/viz/trail                 foxglove.PosesInFrame  per tick: the cells traversed so far
/viz/plan                  foxglove.PosesInFrame  per tick: the Seeker's current plan
/viz/supporter             foxglove.PosesInFrame  per tick while it flies: its route so far
/viz/robots                foxglove.SceneUpdate   per tick: every robot's cell and window
/viz/bits                  commap.TickBits        per tick: θ, n_θ, Σ n_θ, ... (a Plot panel)
=========================  =====================  =============================================

Frame ``map``: x along the columns, y up, so map cell (row r, col c) has its centre at
``(c + 0.5, rows - r - 0.5)`` cells from the grid's bottom-left corner, 1 m per cell unless the
map came from a map_server YAML (:class:`~tools.recording.views.Placement`); grid data start at
the bottom row, as the schema says. Each grid cell carries ``occupancy`` (float32) and ``red
green blue alpha`` (uint8, a grey level: white free, black blocked) for the 3D panel's "RGBA
fields" colour mode. The ``foxglove.*`` schemas are the published JSON Schemas of
``@foxglove/schemas`` (copied unedited into ``tools/recording/data/foxglove/`` by
``tests/js/foxglove_schemas.mjs``; a test compares them with the npm package); schema name =
their title, encoding ``jsonschema``, message encoding ``json``. ``commap.TickBits`` is ours.
"""

from __future__ import annotations

import base64
import functools
import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from mcap.records import Message

from protocol.config import RunConfig

from .mcapio import RecordWriter
from .model import Msg, Recording
from .views import Placement, TickView, ViewStream, robots_of

Cell = tuple[int, int]
FRAME = "map"
GRID, POSES, SCENE, BITS = (
    "foxglove.Grid",
    "foxglove.PosesInFrame",
    "foxglove.SceneUpdate",
    "commap.TickBits",
)
SCHEMA_FILES = {
    GRID: "foxglove/Grid.json",
    POSES: "foxglove/PosesInFrame.json",
    SCENE: "foxglove/SceneUpdate.json",
    BITS: "commap/TickBits.json",
}
PUBLISHED = (GRID, POSES, SCENE)  # the schemas of @foxglove/schemas
FLOAT32, UINT8 = 7, 1  # foxglove.NumericType
LINE_LOOP = 1  # foxglove.LineType
CELL = np.dtype(
    [("occupancy", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1"), ("alpha", "u1")]
)
TOPICS = {
    "/viz/true_map": GRID,
    "/viz/supporter_route": POSES,
    "/viz/estimate": GRID,
    "/viz/trail": POSES,
    "/viz/plan": POSES,
    "/viz/supporter": POSES,
    "/viz/robots": SCENE,
    "/viz/bits": BITS,
}
LATCHED = ("/viz/true_map", "/viz/supporter_route")  # sent once: a late client is sent them too
COLOURS = {"seeker": (0.12, 0.47, 0.71), "supporter": (0.84, 0.15, 0.16)}

View = tuple[str, int, dict[str, Any]]  # (topic, log time in ns, JSON document)


@functools.cache
def schema(name: str) -> bytes:
    """The JSON Schema of ``name`` (one of :data:`SCHEMA_FILES`), as shipped, in compact JSON
    (every file and client carries it: the published SceneUpdate is 50 kB indented, 22 kB not)."""
    text = resources.files("tools.recording").joinpath(f"data/{SCHEMA_FILES[name]}").read_text()
    return json.dumps(json.loads(text), separators=(",", ":"), ensure_ascii=False).encode()


def _time(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _pose(x: float, y: float, q: tuple[float, float, float, float] = (0, 0, 0, 1)) -> dict:
    return {
        "position": {"x": x, "y": y, "z": 0.0},
        "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
    }


def grid_cells(x: npt.ArrayLike) -> npt.NDArray[np.void]:
    """The cells of a ``foxglove.Grid`` of map ``x`` (rows × cols in [0, 1], row 0 on top): the
    bottom row first, occupancy as float32, NaN as ½, a grey level in RGBA."""
    a = np.asarray(x, dtype=np.float64)
    cells = np.zeros(a.shape, dtype=CELL)
    flipped = np.nan_to_num(a[::-1], nan=0.5)  # the bottom row first, as the schema says
    grey = np.rint(255 * (1.0 - np.clip(flipped, 0.0, 1.0))).astype(np.uint8)
    cells["occupancy"] = flipped
    cells["red"] = cells["green"] = cells["blue"] = grey
    cells["alpha"] = 255
    return cells


def grid(x: npt.ArrayLike, log_time: int, place: Placement | None = None) -> dict[str, Any]:
    """A ``foxglove.Grid`` of a map (rows × cols, values in [0, 1], row 0 at the top)."""
    p = place or Placement()
    cells = grid_cells(x)
    rows, cols = cells.shape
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
        "pose": _pose(p.x, p.y, p.quaternion),
        "column_count": cols,
        "cell_size": {"x": p.resolution, "y": p.resolution},
        "row_stride": cols * CELL.itemsize,
        "cell_stride": CELL.itemsize,
        "fields": [{"name": n, "offset": o, "type": t} for n, o, t in fields],
        "data": base64.b64encode(cells.tobytes()).decode("ascii"),
    }


def poses(
    cells: list[Cell], rows: int, log_time: int, place: Placement | None = None
) -> dict[str, Any]:
    """A ``foxglove.PosesInFrame`` through the centres of ``cells`` on a map of ``rows`` rows."""
    p = place or Placement()
    return {
        "timestamp": _time(log_time),
        "frame_id": FRAME,
        "poses": [_pose(*p.centre(c, rows), p.quaternion) for c in cells],
    }


def _colour(role: str, a: float) -> dict[str, float]:
    r, g, b = COLOURS.get(role, (0.5, 0.5, 0.5))
    return {"r": r, "g": g, "b": b, "a": a}


def scene(v: TickView, cfg: RunConfig, place: Placement | None = None) -> dict[str, Any]:
    """A ``foxglove.SceneUpdate``: per robot (entity id = its name) a cube on its cell and a
    line loop around its window (clipped to the map, as it senses)."""
    p, (rows, cols) = place or Placement(), cfg.shape
    ents = []
    for r in v.robots:
        x, y = p.centre(r.pos, rows)
        h = r.robot.window // 2
        top, bottom = max(r.pos[0] - h, 0), min(r.pos[0] + h + 1, rows)
        left, right = max(r.pos[1] - h, 0), min(r.pos[1] + h + 1, cols)
        corners = [
            (left, rows - bottom),
            (right, rows - bottom),
            (right, rows - top),
            (left, rows - top),
        ]
        points = [dict(zip("xyz", (*p.point(u, w), 0.05), strict=True)) for u, w in corners]
        ents.append(
            {
                "timestamp": _time(v.log_time),
                "frame_id": FRAME,
                "id": r.robot.name,
                "lifetime": {"sec": 0, "nsec": 0},
                "frame_locked": False,
                "metadata": [{"key": "role", "value": r.robot.role}],
                "arrows": [],
                "cubes": [
                    {
                        "pose": _pose(x, y, p.quaternion),
                        "size": {"x": 0.8 * p.resolution, "y": 0.8 * p.resolution, "z": 0.2},
                        "color": _colour(r.robot.role, 1.0),
                    }
                ],
                "spheres": [],
                "cylinders": [],
                "lines": [
                    {
                        "type": LINE_LOOP,
                        "pose": _pose(0.0, 0.0),
                        "thickness": 0.1 * p.resolution,
                        "scale_invariant": False,
                        "points": points,
                        "color": _colour(r.robot.role, 1.0),
                        "colors": [],
                        "indices": [],
                    }
                ],
                "triangles": [],
                "texts": [],
                "models": [],
            }
        )
    present = {r.robot.name for r in v.robots}
    gone = [  # a robot that no longer senses (the Supporter landed) leaves the scene
        {"timestamp": _time(v.log_time), "type": 0, "id": r.name}
        for r in robots_of(cfg)
        if r.name not in present
    ]
    return {"deletions": gone, "entities": ents}


def bits(v: TickView) -> dict[str, Any]:
    """A ``commap.TickBits``: the tick's θ and n_θ and the run's running totals."""
    return {
        "timestamp": _time(v.log_time),
        "tick": v.tick,
        "theta": -1 if v.theta is None else v.theta,
        "template": v.template or "",
        "n_theta": v.n_theta,
        "bits": v.bits,
        "payload_bytes": v.payload_bytes,
        "path_bits": v.path_bits,
        "steps": len(v.trail) - 1,
        "cost": v.cost,
    }


def static_views(
    cfg: RunConfig, truth: npt.ArrayLike, t0: int, place: Placement | None = None
) -> list[View]:
    """The views sent once, at the run's first message: the true map and the Supporter's route."""
    out: list[View] = [("/viz/true_map", t0, grid(truth, t0, place))]
    if cfg.mode != "u":
        route = poses(list(cfg.supporter_route), cfg.shape[0], t0, place)
        out.append(("/viz/supporter_route", t0, route))
    return out


def tick_views(v: TickView, cfg: RunConfig, place: Placement | None = None) -> list[View]:
    """The views of one tick, all at its log time."""
    rows, at = cfg.shape[0], v.log_time
    out: list[View] = [
        ("/viz/estimate", at, grid(v.estimate, at, place)),
        ("/viz/trail", at, poses(v.trail, rows, at, place)),
        ("/viz/plan", at, poses(v.plan, rows, at, place)),
    ]
    if v.flown:
        out.append(("/viz/supporter", at, poses(v.flown, rows, at, place)))
    out.append(("/viz/robots", at, scene(v, cfg, place)))
    out.append(("/viz/bits", at, bits(v)))
    return out


def encode(doc: dict[str, Any]) -> bytes:
    """A view document as the bytes every channel carries (compact JSON)."""
    return json.dumps(doc, separators=(",", ":")).encode()


class Views:
    """The Foxglove views of a run fed message by message (a recording or a live run)."""

    def __init__(self, stream: ViewStream, truth: npt.ArrayLike, place: Placement | None = None):
        self.stream, self.truth, self.place = stream, truth, place
        self.started = False

    def add(self, m: Msg) -> list[View]:
        out = (
            []
            if self.started
            else static_views(self.stream.cfg, self.truth, m.log_time, self.place)
        )
        self.started = True
        for v in self.stream.add(m):
            out += tick_views(v, self.stream.cfg, self.place)
        return out

    def finish(self) -> list[View]:
        return [x for v in self.stream.finish() for x in tick_views(v, self.stream.cfg, self.place)]


def views(
    rec: Recording,
    progress: Callable[[Iterator[Any], int], Iterator[Any]] | None = None,
    place: Placement | None = None,
) -> list[View]:
    """Every view message of ``rec``, in time order; ``progress`` wraps the messages."""
    vs = Views(ViewStream(rec, rec.config, rec.truth), rec.truth, place)
    wrap = progress or (lambda it, n: it)
    out: list[View] = []
    for m in wrap(iter(rec.messages), len(rec.messages)):
        out += vs.add(m)
    return out + vs.finish()


@dataclass(frozen=True, slots=True)
class Exported:
    path: Path
    copied: int  # messages of the recording
    added: dict[str, int]  # messages per view topic


def register(writer: RecordWriter) -> dict[str, int]:
    """The view channels on an MCAP writer: topic -> channel id."""
    ids = {n: writer.writer.register_schema(n, "jsonschema", schema(n)) for n in SCHEMA_FILES}
    return {topic: writer.channel(topic, "json", ids[kind]) for topic, kind in TOPICS.items()}


def export(
    rec: Recording,
    target: str | Path,
    overwrite: bool = False,
    progress: Callable[[Iterator[Any], int], Iterator[Any]] | None = None,
    place: Placement | None = None,
) -> Exported:
    """Copy ``rec`` into ``target`` with the view channels added (module docstring); the copy
    is chunked and zstd-compressed like a live recording. ``progress`` wraps the messages."""
    w = RecordWriter(target, rec.scan.header, overwrite)
    try:
        msgs = []
        for loc in rec.scan.records[1:]:
            if isinstance(loc.record, Message):
                msgs.append(loc.record)
            else:
                w.copy(loc.record)
        chans = register(w)
        added = dict.fromkeys(TOPICS, 0)
        viz = views(rec, progress, place)
        merged = sorted(
            [(m.log_time, 0, i) for i, m in enumerate(msgs)]
            + [(t, 1, i) for i, (_, t, _) in enumerate(viz)]
        )
        for _, kind, i in merged:
            if kind == 0:
                w.copy(msgs[i])
            else:
                topic, t, doc = viz[i]
                w.writer.add_message(chans[topic], t, encode(doc), t, added[topic])
                added[topic] += 1
    except BaseException:
        w.abandon()
        raise
    w.finish()
    return Exported(Path(target), len(msgs), {k: v for k, v in added.items() if v})
