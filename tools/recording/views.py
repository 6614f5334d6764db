"""What a viewer shows of a run, tick by tick, computed once for every viewer (DESIGN.md §6).

:class:`ViewStream` is fed a run's messages one at a time, in the order the world recorded them
(from a recording, or live from the world as it records them), and hands out one
:class:`TickView` per tick as soon as the tick is over (its Move, Path and Abstraction are in,
or the next tick begins): the Seeker's estimate after the tick, the cells it knows something
about, its trail and plan, every robot's position and window, and the tick's bits. The Foxglove views
(:mod:`tools.recording.foxglove`: ``commap export``, the live server of ``commap world
--foxglove`` and ``commap replay --foxglove``) and the rosbag2 export
(:mod:`tools.recording.ros2`) are renderings of these, so every viewer shows the same run.

The messages are grouped as every tool groups them (:mod:`tools.recording.grouping`: what does
not fit is left out and named), and the estimate is the one a fresh Seeker computes from the
recorded bytes (:class:`tools.recording.replay.Replayer`, the Seeker alone: the Supporter's
encoder is not rerun, so a view costs one decode and one replan per tick).

Robots are data: each has a name (its keys' name: ``seeker``, ``supporter`` in a pair,
``seeker/0``, ``supporter/1`` in a team) and a role; the run's robots come from its config
(:func:`robots_of`), their positions from their recorded Senses. The grouping reads a pair's
recording (teams run in-process only so far): a team's config is refused with one line.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import numpy.typing as npt
import yaml

from protocol import keys
from protocol.config import RunConfig
from protocol.errors import ProtocolError
from protocol.grid import MOVES, cell_cost
from protocol.messages import path_bits

from .grouping import Grouper
from .model import Fault, FaultLog, Msg, Recording, RecordingError, Tick
from .replay import Replayer

Cell = tuple[int, int]
FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class Placement:
    """Where the grid lies in the frame ``map``: square cells of ``resolution`` metres, the
    bottom-left corner of cell (rows − 1, 0) at (``x``, ``y``), turned by ``yaw`` (rad), as a
    map_server YAML's ``origin`` places its image. Without one: 1 m cells from (0, 0)."""

    resolution: float = 1.0
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    source: str = ""  # the map_server YAML it came from ("" for none)

    def point(self, u: float, v: float) -> tuple[float, float]:
        """Frame coordinates of grid coordinates (``u`` along the columns, ``v`` up the rows,
        in cells, from the bottom-left corner)."""
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        du, dv = u * self.resolution, v * self.resolution
        return (self.x + cy * du - sy * dv, self.y + sy * du + cy * dv)

    def centre(self, cell: Cell, rows: int) -> tuple[float, float]:
        """The centre of map cell (row r, col c); row 0 is the top row."""
        return self.point(cell[1] + 0.5, rows - cell[0] - 0.5)

    @property
    def quaternion(self) -> tuple[float, float, float, float]:
        """The grid's orientation (x, y, z, w): a turn by ``yaw`` about z."""
        return (0.0, 0.0, math.sin(self.yaw / 2), math.cos(self.yaw / 2))


@dataclass(frozen=True, slots=True)
class Robot:
    """One robot of the run: its name (a topic and entity name) and role."""

    name: str
    role: str  # "seeker" or "supporter"
    window: int  # the side of the square it senses, in cells


def robots_of(cfg: RunConfig) -> list[Robot]:
    """The run's robots, named as its keys name them (:func:`protocol.keys.robot`: ``seeker``
    and ``supporter`` in a pair, ``seeker/0``, ``supporter/1``, ... in a team): the Seekers,
    then the Supporters (none in U mode)."""
    out = [
        Robot(keys.robot("seeker", i, cfg.team), "seeker", s.window)
        for i, s in enumerate(cfg.seekers)
    ]
    if cfg.mode != "u":
        out += [
            Robot(keys.robot("supporter", j, cfg.team), "supporter", cfg.supporter_window)
            for j in range(len(cfg.routes))
        ]
    return out


@dataclass(frozen=True, slots=True)
class RobotAt:
    robot: Robot
    pos: Cell  # where it sensed this tick


@dataclass(frozen=True, slots=True)
class TickView:
    """Everything a viewer shows after one tick."""

    tick: int
    log_time: int  # the tick's Move (else its Seeker Sense), ns
    estimate: FloatArray  # the Seeker's estimate after the tick, rows × cols, row 0 on top
    known: BoolArray  # the cells it measured or was sent something about, rows × cols
    trail: list[Cell]  # the cells it has occupied, from its start to after the tick
    plan: list[Cell]  # its plan after the tick, from its position
    robots: list[RobotAt]  # every robot that sensed this tick
    flown: list[Cell]  # the Supporter's route up to this tick ([] once it no longer flies)
    theta: int | None  # the tick's θ (None: no Abstraction)
    template: str | None
    n_theta: int  # its bits (0 when none)
    levels: tuple[int, ...]  # its quantized values, as sent (() when none)
    payload: bytes | None  # its bytes as recorded
    bits: int  # Σ n_θ up to this tick
    payload_bytes: int  # Σ of the Abstractions' bytes up to this tick
    path_bits: int  # Σ of the Paths' bits up to this tick
    cost: float  # accumulated cost (eq. ``acc_cost``) after the tick


@dataclass
class LiveRun(FaultLog):
    """What the grouping needs of a run whose messages arrive one by one (no file)."""

    run_id: str
    config: RunConfig
    faults: dict[int | tuple[int, str], Fault] = field(default_factory=dict)


class ViewStream:
    """A run's :class:`TickView` s from its messages, one message at a time (module docstring).

    ``source`` is the recording (or a :class:`LiveRun`) the messages belong to: faults are
    remembered there, as every tool does. ``truth`` is the true map (for the accumulated cost).
    """

    def __init__(self, source: FaultLog, config: RunConfig, truth: FloatArray) -> None:
        if config.team:  # the recording tools group a pair's messages (teams: in-process only)
            raise RecordingError(
                f"run {source.run_id} is a team ({len(config.seekers)} Seekers, "
                f"{len(config.routes)} Supporters); its views are not made yet: view a pair's run"
            )
        self.cfg = config
        self.grouper = Grouper(source)
        self.replayer = Replayer(config, supporter=False)
        self.robots = robots_of(config)
        self.true_cost = cell_cost(np.asarray(truth, dtype=np.float64), config.a, config.epsilon)
        self.done = 0  # ticks handed out
        self.trail: list[Cell] = [config.seeker_start]
        self.bits = self.payload_bytes = self.path_bits = 0
        self.cost = 0.0
        self.template_names = [t.name for t in config.active_codebook.templates]

    def add(self, m: Msg) -> list[TickView]:
        """Feed one message (file order); the ticks it ends. A message that fits nowhere is
        left out (a fault on ``source``); bytes that the fresh Seeker cannot take raise
        :class:`RecordingError`."""
        self.grouper.offer(m)
        ticks = self.grouper.run.ticks
        ready = len(ticks) if ticks and self._whole(ticks[-1]) else len(ticks) - 1
        return self._emit(ready)

    def _whole(self, t: Tick) -> bool:
        """Has tick ``t`` all its messages? (The Path may be recorded after the Move: they come
        from two publishers; the world records a tick's messages before the next tick begins.)"""
        if t.move_msg is None:
            return False
        helped = self.grouper.run.helped(self.cfg, t.tick)
        return not helped or (t.path is not None and t.abstraction is not None)

    def finish(self) -> list[TickView]:
        """The ticks still open at the end (a last tick whose Move was not recorded)."""
        self.grouper.finish()
        return self._emit(len(self.grouper.run.ticks))

    def _emit(self, upto: int) -> list[TickView]:
        out = []
        ticks = self.grouper.run.ticks
        while self.done < upto:
            t = ticks[self.done]
            nxt = ticks[self.done + 1] if self.done + 1 < len(ticks) else None
            out.append(self._view(t, nxt))
            self.done += 1
        return out

    def _view(self, t: Tick, nxt: Tick | None) -> TickView:
        cfg = self.cfg
        if t.seeker.pos != self.trail[-1]:
            raise RecordingError(
                f"tick {t.tick}: the Seeker is sensed at {list(t.seeker.pos)} but its Moves put "
                f"it at {list(self.trail[-1])}; re-record the run"
            )
        helped = self.grouper.run.helped(cfg, t.tick)
        try:
            step = self.replayer.step(t, helped)
        except ProtocolError as exn:
            raise RecordingError(
                f"tick {t.tick}: the fresh Seeker refused the bytes: {exn}"
            ) from None
        if t.move is not None:
            dr, dc = MOVES[t.move.move]
            pos = (t.seeker.pos[0] + dr, t.seeker.pos[1] + dc)
        else:
            pos = nxt.seeker.pos if nxt is not None else t.seeker.pos
        if not (0 <= pos[0] < cfg.shape[0] and 0 <= pos[1] < cfg.shape[1]):
            raise RecordingError(f"tick {t.tick}: the Seeker's move leaves the map at {list(pos)}")
        if pos != t.seeker.pos:
            self.trail.append(pos)
            self.cost += float(self.true_cost[pos])
        received = t.received if helped and t.abstraction is not None else None
        if received is not None:
            self.bits += received.bits
            self.payload_bytes += len(t.abstraction.data) if t.abstraction else 0
        if t.path_value is not None:
            self.path_bits += path_bits(t.path_value, cfg.shape)
        at: list[RobotAt] = [RobotAt(self.robots[0], t.seeker.pos)]
        if t.supporter is not None and len(self.robots) > 1:
            at.append(RobotAt(self.robots[1], t.supporter.pos))
        flown = list(cfg.supporter_route[: t.tick + 1]) if helped else []
        return TickView(
            tick=t.tick,
            log_time=(t.move_msg or t.seeker_msg).log_time,
            estimate=step.estimate.reshape(cfg.shape).copy(),
            known=step.known.reshape(cfg.shape).copy(),
            trail=list(self.trail),
            plan=list(step.plan),
            robots=at,
            flown=flown,
            theta=received.theta if received else None,
            template=self.template_names[received.theta] if received else None,
            n_theta=received.bits if received else 0,
            levels=tuple(received.levels) if received else (),
            payload=t.abstraction.data if received and t.abstraction else None,
            bits=self.bits,
            payload_bytes=self.payload_bytes,
            path_bits=self.path_bits,
            cost=self.cost,
        )


def stream(
    source: FaultLog,
    config: RunConfig,
    truth: FloatArray,
    messages: list[Msg],
    skip: Callable[[Msg], bool] = lambda m: False,
) -> list[TickView]:
    """Every :class:`TickView` of a whole recording's ``messages`` (``skip``: left out already)."""
    vs = ViewStream(source, config, truth)
    out: list[TickView] = []
    for m in messages:
        if not skip(m):
            out += vs.add(m)
    return out + vs.finish()


def placement_of(rec: Recording) -> tuple[Placement, str]:
    """Where ``rec``'s grid lies: the map_server YAML's ``resolution`` and ``origin`` when the
    map came from one (scaled by the scenario's crop and resampling, so each coarse cell is the
    patch of pixels it was made from), else 1 m cells from (0, 0). The second value is a note
    for the user ("" when there is nothing to say)."""
    spec = rec.scenario.get("map") or {}
    file = spec.get("file")
    if not isinstance(file, str) or not file.lower().endswith((".yaml", ".yml")):
        return Placement(), ""
    path = Path(file)
    default = "cells are placed 1 m apart from (0, 0)"
    if not path.is_file():
        return (
            Placement(),
            f"the map's YAML {file} is not here (run from where the run was); {default}",
        )
    from world.errors import WorldError
    from world.mapsource import load
    from world.rosmap import read_yaml

    try:
        read_yaml(path)  # validates resolution and origin (it keeps neither)
        doc = yaml.safe_load(path.read_text()) or {}
        loaded = load(SimpleNamespace(**spec))
    except (WorldError, OSError, yaml.YAMLError) as exn:
        return Placement(), f"{exn}; {default}"
    if loaded.truth.shape != rec.truth.shape:
        return Placement(), f"{file} no longer gives the recorded map; {default}"
    res = float(doc.get("resolution", 1.0))
    ox, oy, yaw = (float(v) for v in doc.get("origin", [0.0, 0.0, 0.0]))
    r0, c0, r1, c1 = loaded.box
    rows, cols = loaded.truth.shape
    sx, sy = res * (c1 - c0) / cols, res * (r1 - r0) / rows
    note = (
        ""
        if math.isclose(sx, sy, rel_tol=1e-9)
        else f"the map's cells are {sx:g} x {sy:g} m (resampled unevenly); placed as {sx:g} m squares"
    )
    corner = Placement(res, ox, oy, yaw).point(c0, loaded.file_shape[0] - r1)
    return Placement(sx, corner[0], corner[1], yaw, str(path)), note
