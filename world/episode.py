"""The lockstep loop (DESIGN.md §3), written once, and the in-process way to run it.

Per tick ``t``: the world senses for both robots; the Seeker measures, plans and sends its path;
the Supporter (while ``t < T_B,max``) updates its mirror, picks θ and sends it; the Seeker adds it,
replans and moves; the world moves the Seeker, adds the true cost of the entered cell (eq.
``acc_cost``) and ends the episode at the goal or at ``max_steps`` (a capped run is reported).

The loop talks to the robots through :class:`Robots`: ``tools.experiments.inprocess.InProcessRobots`` calls
the sans-IO agents directly, ``world.node.ZenohRobots`` moves the same bytes over Zenoh.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from protocol.codebook import load_codebook, with_nothing
from protocol.config import RunConfig
from protocol.errors import CodebookError, DecodeError
from protocol.grid import MOVES, cell_cost
from protocol.link import SeekerModel
from protocol.messages import decode_path, path_bits
from protocol.window import window_cells

from .errors import ScenarioError
from .mapsource import build_map, feasible_components
from .reach import check_reachable
from .scenario import Scenario, validate

Cell = tuple[int, int]
IndexArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Window:
    """A robot's sensed window at one tick: where it is and the true values, row-major."""

    pos: Cell
    values: FloatArray


@dataclass(frozen=True, slots=True)
class Exchange:
    """The bytes of one tick: the Seeker's path and the Supporter's abstraction (if any), and
    the Seeker's move."""

    path: bytes | None
    abstraction: bytes | None
    move: int


class Robots(Protocol):
    """What the loop needs from the two robots, however they are reached."""

    def step(
        self, tick: int, seeker: Window, supporter: Window | None, ahead: Window | None = None
    ) -> Exchange:
        """Hand both robots their windows (``supporter`` is None once its route has ended or in
        U mode) and return what they exchanged and the Seeker's move.

        ``ahead`` is the Supporter's window of tick ``tick + 1`` when that tick surely comes
        (:func:`sense_ahead`): robots that run concurrently may hand it over as soon as the
        Supporter has answered (the world's Zenoh node does); the next call repeats it as
        ``supporter``."""
        ...


@dataclass
class Episode:
    """The outcome of one episode, with the per-tick trace used by determinism checks."""

    mode: str
    reached: bool = False
    steps: int = 0
    cost: float = 0.0
    oracle_cost: float = 0.0  # filled in by whoever can plan on the truth (tools)
    paper_bits: int = 0  # Σ n_θ
    payload_bytes: int = 0  # Σ ceil(n_θ / 8), the abstraction payloads as produced
    path_bits: int = 0
    path_bytes: int = 0
    messages: int = 0
    trail: list[Cell] = field(default_factory=list)
    thetas: list[int] = field(default_factory=list)
    payloads: list[bytes] = field(default_factory=list)
    tick_seconds: list[float] = field(default_factory=list)  # wall time of each robots.step
    infeasible: int = 0  # cells entered whose true value is above ε (a wall driven through)

    @property
    def outcome(self) -> str:
        """How the episode ended, in words: the goal reached cleanly, only through walls, or not."""
        if not self.reached:
            return "stopped at the step cap"
        if self.infeasible:
            return f"reached the goal only by crossing {self.infeasible} infeasible cells"
        return "reached the goal"


def run_config(scen: Scenario, mode: str) -> RunConfig:
    """The shared parameters the robots get for ``scen`` under ``mode`` (validated)."""
    truth = build_map(scen.map)
    validate(scen, truth.shape)
    try:
        codebook = load_codebook(scen.codebook)
    except CodebookError as exn:
        raise ScenarioError(f"{scen.source}: encoder.codebook: {exn}") from exn
    if codebook.window != scen.supporter_window:
        raise ScenarioError(
            f"{scen.source}: the codebook's window is {codebook.window} but supporter.window is "
            f"{scen.supporter_window}; make them equal"
        )
    if scen.method != "paper":  # not sending must always be a choice (supporter.route_aware)
        codebook = with_nothing(codebook)
    for what, cell in (("seeker.start", scen.seeker_start), ("seeker.goal", scen.goal)):
        if truth[cell] > scen.epsilon:
            raise ScenarioError(
                f"{scen.source}: {what} {list(cell)} is on an infeasible cell (x = {truth[cell]:.3f} > "
                f"epsilon = {scen.epsilon}); move it to a free cell"
            )
    check_reachable(
        feasible_components(scen.map, scen.epsilon), scen.seeker_start, scen.goal, scen.source
    )
    return RunConfig(
        shape=(int(truth.shape[0]), int(truth.shape[1])),
        mode=mode,
        seeker_start=scen.seeker_start,
        goal=scen.goal,
        seeker_window=scen.seeker_window,
        supporter_route=scen.supporter_route,
        supporter_window=scen.supporter_window,
        a=scen.a,
        epsilon=scen.epsilon,
        sigma=scen.sigma,
        n_m=scen.n_m,
        lambda0=scen.lambda0,
        codebook=codebook,
        walls=scen.walls,
        method=scen.method,
    )


def supporter_window(cfg: RunConfig, truth: FloatArray, tick: int) -> Window | None:
    """What the Supporter senses at ``tick`` (``truth`` flat): its route alone decides where it
    is, so this is known before the tick starts. None in U mode and once the route has ended."""
    if cfg.mode == "u" or tick >= cfg.t_max:
        return None
    pos = cfg.supporter_route[tick]
    return Window(pos, truth[window_cells(pos, cfg.supporter_window, cfg.shape)])


def sense_ahead(cfg: RunConfig, tick: int, seeker: Cell, max_steps: int) -> int | None:
    """The tick whose Supporter Sense may go out as soon as tick ``tick`` is answered: ``tick + 1``
    if that tick surely comes and the Supporter senses in it, else None.

    Tick t may be the last when the Seeker (at ``seeker`` during tick t) is next to its goal or
    t+1 is the step cap; a Sense is never sent for a tick that does not come.
    """
    nxt = tick + 1
    near_goal = abs(seeker[0] - cfg.goal[0]) + abs(seeker[1] - cfg.goal[1]) <= 1
    if cfg.mode == "u" or nxt >= min(cfg.t_max, max_steps) or near_goal:
        return None
    return nxt


def lockstep(scen: Scenario, cfg: RunConfig, robots: Robots) -> Episode:
    """Run one episode tick by tick (DESIGN.md §3).

    Every figure is recomputed here from the bytes the robots exchanged: θ and ``n_θ`` by the
    normative decoding side (:class:`protocol.link.SeekerModel`), path bits from the Path.
    """
    truth = np.asarray(build_map(scen.map))
    flat = truth.ravel()
    true_cost = cell_cost(truth, scen.a, scen.epsilon)
    ep = Episode(mode=cfg.mode, trail=[scen.seeker_start])
    model = SeekerModel(cfg)
    pos = scen.seeker_start
    for tick in range(scen.max_steps):
        cells = window_cells(pos, scen.seeker_window, cfg.shape)
        bwin = supporter_window(cfg, flat, tick)
        nxt = sense_ahead(cfg, tick, pos, scen.max_steps)
        ahead = None if nxt is None else supporter_window(cfg, flat, nxt)
        t0 = time.perf_counter()
        ex = robots.step(tick, Window(pos, flat[cells]), bwin, ahead)
        ep.tick_seconds.append(time.perf_counter() - t0)
        model.seeker_at(pos)
        if bwin is not None:
            if ex.path is None or ex.abstraction is None:
                raise RuntimeError(f"tick {tick}: the robots exchanged no path or no abstraction")
            path = decode_path(ex.path, cfg.shape)
            if path.start != pos:
                raise DecodeError(
                    f"tick {tick}: the Seeker's path starts at {path.start}, not at {pos}"
                )
            ep.path_bits += path_bits(path, cfg.shape)
            ep.path_bytes += len(ex.path)
            got = model.abstraction(tick, ex.abstraction)
            ep.paper_bits += got.bits
            ep.payload_bytes += len(ex.abstraction)
            ep.messages += 1
            ep.thetas.append(got.theta)
            ep.payloads.append(ex.abstraction)
        if not 0 <= ex.move < len(MOVES):
            raise DecodeError(f"tick {tick}: move {ex.move} is not one of 0..3")
        dr, dc = MOVES[ex.move]
        pos = (pos[0] + dr, pos[1] + dc)
        if not (0 <= pos[0] < cfg.shape[0] and 0 <= pos[1] < cfg.shape[1]):
            raise DecodeError(f"tick {tick}: the Seeker's move leaves the map at {pos}")
        ep.trail.append(pos)
        ep.cost += float(true_cost[pos])
        ep.infeasible += int(truth[pos] > scen.epsilon)
        ep.steps = tick + 1
        if pos == scen.goal:
            ep.reached = True
            break
    return ep


def fi_equivalent_bits(cfg: RunConfig, trail: list[Cell], ticks: int) -> int:
    """Bits FI would have sent along this trail: ``n_m`` per cell of the Supporter's windows
    that the Seeker had neither measured nor been sent, over the first ``ticks`` ticks."""
    known = np.zeros(cfg.shape[0] * cfg.shape[1], dtype=bool)
    total = 0
    for tick in range(min(ticks, cfg.t_max, len(trail))):
        known[window_cells(trail[tick], cfg.seeker_window, cfg.shape)] = True
        window = window_cells(cfg.supporter_route[tick], cfg.supporter_window, cfg.shape)
        new = window[~known[window]]
        total += new.size
        known[new] = True
    return total * cfg.n_m
