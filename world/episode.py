"""The lockstep loop (DESIGN.md §3), written once, and the in-process way to run it.

Per tick ``t``: the world senses for both robots; the Seeker measures, plans and sends its path;
the Supporter (while ``t < T_B,max``) updates its mirror, picks θ and sends it; the Seeker adds it,
replans and moves; the world moves the Seeker, adds the true cost of the entered cell (eq.
``acc_cost``) and ends the episode at the goal or at ``max_steps`` (a capped run is reported).

The loop talks to the robots through :class:`Robots`; :class:`InProcessRobots` calls the sans-IO
agents directly, the distributed runner moves the same bytes over Zenoh.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from protocol.codebook import load_codebook
from protocol.config import RunConfig
from protocol.errors import CodebookError
from protocol.messages import decode_path, path_bits
from protocol.window import window_cells
from seeker.agent import SeekerAgent
from seeker.planner import MOVES, cell_cost, plan
from supporter.agent import Sent, SupporterAgent

from .errors import ScenarioError
from .mapsource import build_map
from .scenario import Scenario, validate

Cell = tuple[int, int]
IndexArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]


class Robots(Protocol):
    """What the loop needs from the two robots, however they are reached."""

    def seeker_sense(
        self, tick: int, pos: Cell, cells: IndexArray, values: FloatArray
    ) -> bytes: ...
    def supporter_step(
        self, tick: int, pos: Cell, cells: IndexArray, values: FloatArray, path: bytes
    ) -> Sent: ...
    def seeker_abstraction(self, tick: int, payload: bytes) -> None: ...
    def seeker_move(self, tick: int) -> int: ...


@dataclass
class Episode:
    """The outcome of one episode, with the per-tick trace used by determinism checks."""

    mode: str
    reached: bool = False
    steps: int = 0
    cost: float = 0.0
    oracle_cost: float = 0.0
    paper_bits: int = 0  # Σ n_θ
    payload_bytes: int = 0  # Σ ceil(n_θ / 8), the abstraction payloads as produced
    path_bits: int = 0
    path_bytes: int = 0
    messages: int = 0
    trail: list[Cell] = field(default_factory=list)
    thetas: list[int] = field(default_factory=list)
    payloads: list[bytes] = field(default_factory=list)

    @property
    def hit_cap(self) -> bool:
        return not self.reached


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
    for what, cell in (("seeker.start", scen.seeker_start), ("seeker.goal", scen.goal)):
        if truth[cell] > scen.epsilon:
            raise ScenarioError(
                f"{scen.source}: {what} {list(cell)} is on an infeasible cell (x = {truth[cell]:.3f} > "
                f"epsilon = {scen.epsilon}); move it to a free cell"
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
    )


class InProcessRobots:
    """Both agents in this process, exchanging the encoded bytes directly."""

    def __init__(self, cfg: RunConfig) -> None:
        self.seeker = SeekerAgent(cfg)
        self.supporter = SupporterAgent(cfg) if cfg.mode != "u" else None

    def seeker_sense(self, tick: int, pos: Cell, cells: IndexArray, values: FloatArray) -> bytes:
        return self.seeker.on_sense(tick, pos, cells, values)

    def supporter_step(
        self, tick: int, pos: Cell, cells: IndexArray, values: FloatArray, path: bytes
    ) -> Sent:
        assert self.supporter is not None
        self.supporter.on_sense(tick, pos, cells, values)
        return self.supporter.on_path(path)

    def seeker_abstraction(self, tick: int, payload: bytes) -> None:
        self.seeker.on_abstraction(payload)

    def seeker_move(self, tick: int) -> int:
        return self.seeker.next_move()


def oracle_cost(scen: Scenario) -> float:
    """Cost of the optimal path on the true map: the lower bound of every framework."""
    truth = build_map(scen.map)
    return plan(
        cell_cost(np.asarray(truth), scen.a, scen.epsilon), scen.seeker_start, scen.goal
    ).cost


def lockstep(scen: Scenario, cfg: RunConfig, robots: Robots) -> Episode:
    """Run one episode tick by tick (DESIGN.md §3)."""
    truth = np.asarray(build_map(scen.map))
    flat = truth.ravel()
    true_cost = cell_cost(truth, scen.a, scen.epsilon)
    ep = Episode(mode=cfg.mode, trail=[scen.seeker_start])
    pos = scen.seeker_start
    helped = cfg.mode != "u"
    for tick in range(scen.max_steps):
        cells = window_cells(pos, scen.seeker_window, cfg.shape)
        path = robots.seeker_sense(tick, pos, cells, flat[cells])
        if helped and tick < cfg.t_max:
            ep.path_bits += path_bits(decode_path(path, cfg.shape), cfg.shape)
            ep.path_bytes += len(path)
            bpos = cfg.supporter_route[tick]
            bcells = window_cells(bpos, scen.supporter_window, cfg.shape)
            sent = robots.supporter_step(tick, bpos, bcells, flat[bcells], path)
            robots.seeker_abstraction(tick, sent.payload)
            ep.paper_bits += sent.bits
            ep.payload_bytes += len(sent.payload)
            ep.messages += 1
            ep.thetas.append(sent.theta)
            ep.payloads.append(sent.payload)
        dr, dc = MOVES[robots.seeker_move(tick)]
        pos = (pos[0] + dr, pos[1] + dc)
        ep.trail.append(pos)
        ep.cost += float(true_cost[pos])
        ep.steps = tick + 1
        if pos == scen.goal:
            ep.reached = True
            break
    ep.oracle_cost = oracle_cost(scen)
    return ep


def run_episode(scen: Scenario, mode: str = "as") -> Episode:
    """One episode in this process."""
    cfg = run_config(scen, mode)
    return lockstep(scen, cfg, InProcessRobots(cfg))
