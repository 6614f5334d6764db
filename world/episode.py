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
from collections.abc import Callable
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
from .flight import Flight, expects_fly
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
    """The bytes of one tick: each Seeker's path (by Seeker index; none in a tick no Supporter
    senses), each link's abstraction (by ``(supporter, seeker)``), each Seeker's move, and under
    the scout route each Supporter's ``fly`` to the next tick (by Supporter index)."""

    paths: dict[int, bytes]
    abstractions: dict[tuple[int, int], bytes]
    moves: dict[int, int]
    flies: dict[int, bytes] = field(default_factory=dict)

    @staticmethod
    def of_pair(
        path: bytes | None, abstraction: bytes | None, move: int, fly: bytes | None = None
    ) -> Exchange:
        """A pair's tick: Seeker 0's path and move, the one link's abstraction (or none), the
        Supporter's fly (the scout route)."""
        return Exchange(
            {} if path is None else {0: path},
            {} if abstraction is None else {(0, 0): abstraction},
            {0: move},
            {} if fly is None else {0: fly},
        )

    @property
    def fly(self) -> bytes | None:
        """Supporter 0's fly (a pair's)."""
        return self.flies.get(0)

    @property
    def path(self) -> bytes | None:
        """Seeker 0's path (a pair's)."""
        return self.paths.get(0)

    @property
    def abstraction(self) -> bytes | None:
        """The abstraction of link (0, 0) (a pair's)."""
        return self.abstractions.get((0, 0))

    @property
    def move(self) -> int:
        return self.moves[0]


# a Supporter's window of the next tick, or under the scout route how to sense it once its
# ``fly`` has come (the function checks the move, raising DecodeError, and senses there)
Ahead = Window | Callable[[bytes], Window]


class PairRobots:
    """The :class:`Robots` of a pair written pair-shaped: ``pair_step(tick, seeker, supporter,
    ahead)`` with Supporter 0's windows (None when it does not sense) returns the tick's
    :class:`Exchange`. For test doubles that drive the nodes of a pair directly."""

    def pair_step(
        self, tick: int, seeker: Window, supporter: Window | None, ahead: Ahead | None
    ) -> Exchange:
        raise NotImplementedError

    def step(
        self,
        tick: int,
        seekers: dict[int, Window],
        supporters: dict[int, Window],
        ahead: dict[int, Ahead],
    ) -> Exchange:
        return self.pair_step(tick, seekers[0], supporters.get(0), ahead.get(0))


class Robots(Protocol):
    """What the loop needs from the robots, however they are reached."""

    def step(
        self,
        tick: int,
        seekers: dict[int, Window],
        supporters: dict[int, Window],
        ahead: dict[int, Ahead],
    ) -> Exchange:
        """Hand every Seeker still going and every Supporter that senses at ``tick`` (none in U
        mode, none once its route has ended) their windows, by index; return what they
        exchanged and the Seekers' moves.

        ``ahead`` holds the Supporters' windows of tick ``tick + 1`` when that tick surely comes
        (:func:`sense_ahead`): robots that run concurrently may hand one over as soon as its
        Supporter has answered (the world's Zenoh node does; under the scout route, once its
        ``fly`` has come: then ``ahead`` holds how to sense it from the fly); the next call
        repeats it."""
        ...


@dataclass
class SeekerRun:
    """One Seeker's part of an episode."""

    trail: list[Cell]
    reached: bool = False
    steps: int = 0  # its moves (the tick it reached its goal + 1, or the episode's length)
    cost: float = 0.0
    oracle_cost: float = 0.0  # filled in by whoever can plan on the truth (tools)
    infeasible: int = 0


@dataclass
class LinkStats:
    """What one link (Supporter j → Seeker i) carried: the law's bits and the payloads."""

    paper_bits: int = 0  # Σ n_θ
    payload_bytes: int = 0  # Σ ceil(n_θ / 8)
    messages: int = 0
    thetas: list[int] = field(default_factory=list)


@dataclass
class Episode:
    """The outcome of one episode, with the per-tick trace used by determinism checks.

    The top-level figures are the team's: ``reached`` when every Seeker reached its goal,
    ``steps`` the ticks run, ``cost`` (and ``oracle_cost``) summed over the Seekers, the bits
    summed over the links; ``seekers`` and ``links`` hold each robot's and each link's part.
    ``trail`` is Seeker 0's; ``thetas`` and ``payloads`` every abstraction, tick by tick, Seeker
    by Seeker, Supporter by Supporter. For a pair these are the pair's figures.
    """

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
    seekers: list[SeekerRun] = field(default_factory=list)
    links: dict[tuple[int, int], LinkStats] = field(default_factory=dict)
    supporter_trail: list[Cell] = field(default_factory=list)  # Supporter 0's cell per tick sensed
    fly_bytes: int = 0  # the scout route's fly messages (simulation plane, not map bandwidth)
    flies: int = 0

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
    try:
        truth = build_map(scen.map)
    except ScenarioError as exn:  # MapError too: name the scenario file as well as the key
        if str(exn).startswith(scen.source):
            raise
        raise ScenarioError(f"{scen.source}: {exn}") from None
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
    comps = feasible_components(scen.map, scen.epsilon)
    for i, sk in enumerate(scen.seekers):
        name = "seeker" if not scen.team else f"seeker[{i}]"
        for what, cell in ((f"{name}.start", sk.start), (f"{name}.goal", sk.goal)):
            if truth[cell] > scen.epsilon:
                raise ScenarioError(
                    f"{scen.source}: {what} {list(cell)} is on an infeasible cell (x = "
                    f"{truth[cell]:.3f} > epsilon = {scen.epsilon}); move it to a free cell"
                )
        check_reachable(comps, sk.start, sk.goal, scen.source)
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
        more_seekers=scen.more_seekers,
        more_routes=scen.more_routes,
        route=scen.route,
        speed=scen.speed,
    )


def supporter_window(
    cfg: RunConfig, truth: FloatArray, tick: int, supporter: int = 0, flight: Flight | None = None
) -> Window | None:
    """What Supporter ``supporter`` senses at ``tick`` (``truth`` flat): its route alone decides
    where it is, so this is known before the tick starts (under the scout route: the cell its
    ``fly`` named, kept by ``flight``: Supporter 0's, a scout flies only in a pair). None in U
    mode and once its route has ended."""
    route = cfg.routes[supporter]
    if cfg.mode == "u" or tick >= len(route):
        return None
    pos = flight.at(tick) if flight is not None and supporter == 0 else route[tick]
    return _window_at(cfg, truth, pos)


def _window_at(cfg: RunConfig, truth: FloatArray, pos: Cell) -> Window:
    return Window(pos, truth[window_cells(pos, cfg.supporter_window, cfg.shape)])


def _ahead(cfg: RunConfig, truth: FloatArray, tick: int, flight: Flight) -> Ahead:
    """Under the scout route, how the next tick's window follows from the Supporter's fly."""
    return lambda payload: _window_at(cfg, truth, flight.check(tick, payload))


def sense_ahead(
    cfg: RunConfig, tick: int, seekers: list[tuple[Cell, Cell]], max_steps: int, supporter: int = 0
) -> int | None:
    """The tick whose Sense for Supporter ``supporter`` may go out as soon as tick ``tick`` is
    answered: ``tick + 1`` if that tick surely comes and the Supporter senses in it, else None.

    ``seekers``: (position during tick t, goal) of every Seeker still going. Tick t may be the
    last when each of them is next to its goal (a goal next to a Seeker is always reached in
    that tick: its one-move path is strictly cheapest) or t+1 is the step cap; a Sense is never
    sent for a tick that does not come.
    """
    nxt = tick + 1
    far = any(_dist(p, g) > 1 for p, g in seekers)
    if cfg.mode == "u" or nxt >= min(len(cfg.routes[supporter]), max_steps) or not far:
        return None
    return nxt


def _dist(a: Cell, b: Cell) -> int:
    return abs(a[0] - b[0]) + abs(a[1] - b[1])


def lockstep(scen: Scenario, cfg: RunConfig, robots: Robots) -> Episode:
    """Run one episode tick by tick (DESIGN.md §3; a team's tick: docs/protocol.md, "Teams").

    Every figure is recomputed here from the bytes the robots exchanged: θ and ``n_θ`` by the
    normative decoding side (:class:`protocol.link.SeekerModel`, one per Seeker), path bits
    from the Paths. A Seeker that reaches its goal leaves the run; the episode ends when every
    Seeker has, or at ``max_steps``.
    """
    truth = np.asarray(build_map(scen.map))
    flat = truth.ravel()
    true_cost = cell_cost(truth, scen.a, scen.epsilon)
    specs = cfg.seekers
    runs = [SeekerRun(trail=[s.start]) for s in specs]
    ep = Episode(mode=cfg.mode, trail=runs[0].trail, seekers=runs)
    models = [SeekerModel(cfg, i) for i in range(len(specs))]
    pos = [s.start for s in specs]
    going = list(range(len(specs)))
    flight = Flight(cfg)  # Supporter 0's cells (a scout flies only in a pair)
    for tick in range(scen.max_steps):
        wins = {
            i: Window(pos[i], flat[window_cells(pos[i], specs[i].window, cfg.shape)]) for i in going
        }
        helpers = cfg.helpers(tick)
        bwins = {
            j: w for j in helpers if (w := supporter_window(cfg, flat, tick, j, flight)) is not None
        }
        ahead: dict[int, Ahead] = {}
        for j in range(cfg.supporters):
            nxt = sense_ahead(
                cfg, tick, [(pos[i], specs[i].goal) for i in going], scen.max_steps, j
            )
            if nxt is not None and cfg.route == "scout":
                ahead[j] = _ahead(cfg, flat, tick, flight)
            elif nxt is not None and (w := supporter_window(cfg, flat, nxt, j)) is not None:
                ahead[j] = w
        t0 = time.perf_counter()
        ex = robots.step(tick, wins, bwins, ahead)
        ep.tick_seconds.append(time.perf_counter() - t0)
        for i in going:
            _account(ep, models[i], cfg, tick, i, pos[i], helpers, ex)
        if 0 in bwins:
            _flown(ep, flight, models, cfg, tick, bwins[0].pos, ex)
        for i in going:
            run = runs[i]
            move = ex.moves.get(i)
            if move is None or not 0 <= move < len(MOVES):
                raise DecodeError(f"tick {tick}: seeker {i}'s move {move} is not one of 0..3")
            dr, dc = MOVES[move]
            p = (pos[i][0] + dr, pos[i][1] + dc)
            if not (0 <= p[0] < cfg.shape[0] and 0 <= p[1] < cfg.shape[1]):
                raise DecodeError(f"tick {tick}: seeker {i}'s move leaves the map at {p}")
            if _dist(pos[i], specs[i].goal) == 1 and p != specs[i].goal:
                raise DecodeError(
                    f"tick {tick}: seeker {i} is next to its goal {list(specs[i].goal)} but moved "
                    f"to {list(p)}; a Seeker next to its goal takes that step"
                )
            pos[i] = p
            run.trail.append(p)
            run.cost += float(true_cost[p])
            run.infeasible += int(truth[p] > scen.epsilon)
            run.steps = tick + 1
            run.reached = p == specs[i].goal
        going = [i for i in going if not runs[i].reached]
        ep.steps = tick + 1
        if not going:
            break
    ep.reached = all(r.reached for r in runs)
    ep.cost = sum(r.cost for r in runs)
    ep.infeasible = sum(r.infeasible for r in runs)
    return ep


def _flown(
    ep: Episode,
    flight: Flight,
    models: list[SeekerModel],
    cfg: RunConfig,
    tick: int,
    at: Cell,
    ex: Exchange,
) -> None:
    """Supporter 0 sensed at ``at``; under the scout route its fly to the next tick is checked
    against the motion model (the world is the authority) and becomes that tick's cell."""
    ep.supporter_trail.append(at)
    if not expects_fly(cfg, tick):
        return
    fly = ex.flies.get(0)
    if fly is None:
        raise DecodeError(f"tick {tick}: the Supporter sent no fly to tick {tick + 1}")
    cell = flight.accept(tick, fly)
    for m in models:
        m.supporter_moved(cell)
    ep.fly_bytes, ep.flies = flight.fly_bytes, flight.flies


def _account(
    ep: Episode,
    model: SeekerModel,
    cfg: RunConfig,
    tick: int,
    i: int,
    pos: Cell,
    helpers: tuple[int, ...],
    ex: Exchange,
) -> None:
    """Seeker ``i``'s share of tick ``tick``: its measurement, its path, every link to it."""
    model.seeker_at(pos)
    if not helpers:
        return
    payload = ex.paths.get(i)
    got = [(j, ex.abstractions.get((j, i))) for j in helpers]
    if payload is None or any(p is None for _, p in got):
        raise RuntimeError(f"tick {tick}: seeker {i} exchanged no path or lacks an abstraction")
    path = decode_path(payload, cfg.shape)
    if path.start != pos:
        raise DecodeError(f"tick {tick}: seeker {i}'s path starts at {path.start}, not at {pos}")
    ep.path_bits += path_bits(path, cfg.shape)
    ep.path_bytes += len(payload)
    received = model.abstractions(tick, [(j, p) for j, p in got if p is not None])
    for (j, p), r in zip(got, received, strict=True):
        assert p is not None
        link = ep.links.setdefault((j, i), LinkStats())
        link.paper_bits += r.bits
        link.payload_bytes += len(p)
        link.messages += 1
        link.thetas.append(r.theta)
        ep.paper_bits += r.bits
        ep.payload_bytes += len(p)
        ep.messages += 1
        ep.thetas.append(r.theta)
        ep.payloads.append(p)


def fi_equivalent_bits(
    cfg: RunConfig,
    trail: list[Cell],
    ticks: int,
    seeker: int = 0,
    supporter: list[Cell] | None = None,
) -> int:
    """Bits FI would have sent to Seeker ``seeker`` along this trail: ``n_m`` per cell of each
    flying Supporter's window that the Seeker had neither measured nor been sent at the tick's
    start (every FI Supporter sends those, in parallel), over the first ``ticks`` ticks.
    ``supporter``: Supporter 0's cells tick by tick (the scout route's; by default its route)."""
    known = np.zeros(cfg.shape[0] * cfg.shape[1], dtype=bool)
    window = cfg.seekers[seeker].window
    total = 0
    for tick in range(min(ticks, len(trail))):
        known[window_cells(trail[tick], window, cfg.shape)] = True
        sent = []
        for j in cfg.helpers(tick):
            if j == 0 and supporter is not None:
                if tick >= len(supporter):
                    continue
                at = supporter[tick]
            else:
                at = cfg.routes[j][tick]
            cells = window_cells(at, cfg.supporter_window, cfg.shape)
            new = cells[~known[cells]]
            total += new.size
            sent.append(new)
        for new in sent:
            known[new] = True
    return total * cfg.n_m


def fi_team_bits(cfg: RunConfig, ep: Episode) -> int:
    """:func:`fi_equivalent_bits` over every Seeker of ``ep`` (a pair's: its one Seeker's)."""
    if len(ep.seekers) == 1:
        ticks = ep.messages if len(ep.links) < 2 else ep.steps
        return fi_equivalent_bits(cfg, ep.trail, ticks, supporter=ep.supporter_trail or None)
    return sum(fi_equivalent_bits(cfg, r.trail, r.steps, i) for i, r in enumerate(ep.seekers))
