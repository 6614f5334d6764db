"""``commap export RUN.mcap OUT --ros2``: a rosbag2 bag of ROS 2 messages, for ROS 2 tools.

Another rendering of :mod:`tools.recording.views` (the Foxglove views are the other), written
with ``rosbags`` (its ``rosbag2.Writer``, MCAP storage, CDR by its typestore: no hand-written
serialiser). OUT is a directory with ``metadata.yaml`` and one MCAP file, rosbag2 format version
:data:`BAG_VERSION`, message definitions of ROS 2 :data:`DISTRO`:

==========================  ============================  =======================================
topic                       type                          messages
==========================  ============================  =======================================
/map                        nav_msgs/msg/OccupancyGrid    one, at the first message: the true map
/seeker/estimate            nav_msgs/msg/OccupancyGrid    per tick: the Seeker's estimate after it
/seeker/trail               nav_msgs/msg/Path             per tick: the cells traversed so far
/seeker/plan                nav_msgs/msg/Path             per tick: its current plan
/<robot>/pose               geometry_msgs/msg/PoseStamped per tick it senses: each robot's cell
/supporter/route            nav_msgs/msg/Path             one, at the first message
/abstraction                std_msgs/msg/String           per tick: θ, n_θ, levels, totals (JSON)
==========================  ============================  =======================================

Occupancy in ROS's convention: ``round(100 x)`` in 0..100, and -1 (unknown) where the Seeker
knows nothing of a cell (neither measured it nor was sent a block holding it: it estimates the
prior ½ there). ``/map`` and ``/supporter/route`` are offered ``transient_local`` (latched, as
map_server's ``/map`` is), so a subscriber that joins late (RViz) still gets them. Frame
``map``; the grid's placement (resolution, origin) is :class:`~tools.recording.views.Placement`:
the map_server YAML's when the map came from one, else 1 m cells from (0, 0).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from .model import Recording, RecordingError
from .views import Placement, TickView, ViewStream

DISTRO = "jazzy"
BAG_VERSION: Final = 9
FRAME = "map"
OCCUPANCY, PATH, POSE, STRING = (
    "nav_msgs/msg/OccupancyGrid",
    "nav_msgs/msg/Path",
    "geometry_msgs/msg/PoseStamped",
    "std_msgs/msg/String",
)


@dataclass(frozen=True, slots=True)
class Bag:
    path: Path
    counts: dict[str, int]  # messages per topic


def occupancy(x: npt.ArrayLike, known: npt.ArrayLike | None = None) -> npt.NDArray[np.int8]:
    """ROS occupancy of a map (rows × cols in [0, 1], row 0 on top): row-major from the bottom
    row, ``round(100 x)``, -1 where ``known`` is False or the value is NaN."""
    a = np.asarray(x, dtype=np.float64)[::-1]
    out = np.rint(100 * np.clip(np.nan_to_num(a, nan=0.0), 0.0, 1.0)).astype(np.int8)
    out[np.isnan(a)] = -1
    if known is not None:
        out[~np.asarray(known, dtype=bool)[::-1]] = -1
    return out.ravel()


class _Messages:
    """ROS message objects of the typestore, in the frame ``map``, placed by ``place``."""

    def __init__(self, typestore: Any, rows: int, place: Placement) -> None:
        self.ts, self.rows, self.place = typestore, rows, place
        self.T = typestore.types

    def header(self, ns: int) -> Any:
        stamp = self.T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=FRAME)

    def pose(self, x: float, y: float) -> Any:
        q = self.place.quaternion
        return self.T["geometry_msgs/msg/Pose"](
            position=self.T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
            orientation=self.T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        )

    def grid(self, x: npt.ArrayLike, ns: int, t0: int, known: npt.ArrayLike | None = None) -> Any:
        a = np.asarray(x)
        info = self.T["nav_msgs/msg/MapMetaData"](
            map_load_time=self.header(t0).stamp,
            resolution=self.place.resolution,
            width=a.shape[1],
            height=a.shape[0],
            origin=self.pose(self.place.x, self.place.y),
        )
        return self.T[OCCUPANCY](header=self.header(ns), info=info, data=occupancy(a, known))

    def stamped(self, cell: tuple[int, int], ns: int) -> Any:
        return self.T[POSE](
            header=self.header(ns), pose=self.pose(*self.place.centre(cell, self.rows))
        )

    def path(self, cells: list[tuple[int, int]], ns: int) -> Any:
        return self.T[PATH](header=self.header(ns), poses=[self.stamped(c, ns) for c in cells])

    def string(self, doc: dict[str, Any]) -> Any:
        return self.T[STRING](data=json.dumps(doc, separators=(",", ":")))


def abstraction_doc(v: TickView) -> dict[str, Any]:
    """The ``/abstraction`` JSON of a tick."""
    return {
        "tick": v.tick,
        "theta": v.theta,
        "template": v.template,
        "n_theta": v.n_theta,
        "levels": list(v.levels),
        "payload": v.payload.hex() if v.payload is not None else None,
        "bits": v.bits,
        "payload_bytes": v.payload_bytes,
        "path_bits": v.path_bits,
        "cost": v.cost,
    }


def export_ros2(
    rec: Recording,
    target: str | Path,
    overwrite: bool = False,
    progress: Callable[[Iterator[Any], int], Iterator[Any]] | None = None,
    place: Placement | None = None,
) -> Bag:
    """Write ``rec`` as a rosbag2 bag in the directory ``target`` (module docstring)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    out = Path(target)
    scratch = out.with_name(f".{out.name}.partial")  # the bag is made here, then moved
    if scratch.exists():
        shutil.rmtree(scratch)
    scratch.mkdir(parents=True)
    tmp = scratch / out.name  # rosbag2 names its file after the bag's directory
    ts = get_typestore(Stores.ROS2_JAZZY)
    p = place or Placement()
    mk = _Messages(ts, rec.config.shape[0], p)
    zero = QosTime(0, 0)
    latched = Qos(
        QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
        zero, zero, QosLiveliness.AUTOMATIC, zero, False,
    )  # fmt: skip
    counts: dict[str, int] = {}
    try:
        with Writer(tmp, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP) as w:
            conns: dict[str, Any] = {}

            def put(topic: str, kind: str, msg: Any, ns: int, qos: Qos | None = None) -> None:
                if topic not in conns:
                    profiles = [qos] if qos is not None else []
                    conns[topic] = w.add_connection(
                        topic, kind, typestore=ts, offered_qos_profiles=profiles
                    )
                w.write(conns[topic], ns, ts.serialize_cdr(msg, kind))
                counts[topic] = counts.get(topic, 0) + 1

            w.set_custom_data("commap.run_id", rec.run_id)
            w.set_custom_data("commap.recording", str(rec.path))
            t0 = rec.messages[0].log_time if rec.messages else 0
            put("/map", OCCUPANCY, mk.grid(rec.truth, t0, t0), t0, latched)
            if rec.config.mode != "u":
                route = mk.path(list(rec.config.supporter_route), t0)
                put("/supporter/route", PATH, route, t0, latched)
            vs = ViewStream(rec, rec.config, rec.truth)
            wrap = progress or (lambda it, n: it)
            views: list[TickView] = []
            for m in wrap(iter(rec.messages), len(rec.messages)):
                views += vs.add(m)
                for v in _drain(views):
                    _tick(put, mk, v, t0)
            for v in vs.finish():
                _tick(put, mk, v, t0)
    except BaseException:
        shutil.rmtree(scratch, ignore_errors=True)
        raise
    if out.exists():
        if not overwrite:
            shutil.rmtree(scratch, ignore_errors=True)
            raise RecordingError(f"{out} exists; choose another output (or --force)")
        if out.is_dir():
            shutil.rmtree(out)
        else:
            out.unlink()
    tmp.rename(out)
    scratch.rmdir()
    return Bag(out, counts)


def _drain(views: list[TickView]) -> list[TickView]:
    out = list(views)
    views.clear()
    return out


def _tick(put: Callable[..., None], mk: _Messages, v: TickView, t0: int) -> None:
    at = v.log_time
    put("/seeker/estimate", OCCUPANCY, mk.grid(v.estimate, at, t0, v.known), at)
    put("/seeker/trail", PATH, mk.path(v.trail, at), at)
    put("/seeker/plan", PATH, mk.path(v.plan, at), at)
    for r in v.robots:
        put(f"/{r.robot.name}/pose", POSE, mk.stamped(r.pos, at), at)
    put("/abstraction", STRING, mk.string(abstraction_doc(v)), at)
