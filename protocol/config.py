"""The parameters every robot of a run shares (sent by the world at the handshake).

A run is a team: Seekers ``0..M-1`` and Supporters ``0..K-1`` (docs/protocol.md, "Teams"). The
pair's fields (``seeker_start``, ``goal``, ``seeker_window``, ``supporter_route``) are robot 0's;
``more_seekers`` and ``more_routes`` hold robots 1 and up, so a pair's config, and its Hello
bytes, are what they were before teams.
"""

from __future__ import annotations

from dataclasses import dataclass

from . import keys
from .codebook import Codebook, full_resolution
from .scout import MAX_SPEED, ROUTES

MODES = ("as", "fi", "u")
# how the Seeker prices a cell it has measured infeasible (seeker.planner.planning_cost)
WALLS = ("measured", "paper")
# how the Supporter picks θ (supporter.encoder: "paper" is Algorithm 1; see supporter.route_aware)
METHODS = ("paper", "route", "guarded")
# a scenario's [encoder] method when it names none; "guarded" (docs/encoder.md) is not the
# default: it did not beat the paper's encoder on both built-ins (README, "Encoders")
DEFAULT_METHOD = "paper"
# the method the suite compares with the paper's (issue 12's candidate for the default)
CANDIDATE_METHOD = "guarded"
Cell = tuple[int, int]
MAX_TEAM = 16  # robots of one role in a run (Seekers, and Supporters): bounds the Hello
# cells of a run's map: every robot keeps a few dozen per-cell arrays (about 190 B a cell, ~1 GB
# at this bound; world/bounds.py says how it was measured), so a Hello over it is refused before
# a robot allocates anything
MAX_RUN_CELLS = 2048 * 2048


@dataclass(frozen=True, slots=True)
class SeekerSpec:
    """One Seeker of a team: where it starts, its goal and its window's side."""

    start: Cell
    goal: Cell
    window: int


@dataclass(frozen=True, slots=True)
class RunConfig:
    """What every robot of the run knows before tick 0."""

    shape: tuple[int, int]
    mode: str  # "as" abstraction selection, "fi" fully informed, "u" uninformed
    seeker_start: Cell
    goal: Cell
    seeker_window: int
    supporter_route: tuple[Cell, ...]
    supporter_window: int
    a: float
    epsilon: float
    sigma: float
    n_m: int
    lambda0: float
    codebook: Codebook
    walls: str = "measured"
    method: str = "paper"
    more_seekers: tuple[SeekerSpec, ...] = ()  # Seekers 1..M-1
    more_routes: tuple[tuple[Cell, ...], ...] = ()  # the routes of Supporters 1..K-1
    # "fixed": the Supporter flies ``supporter_route``; "scout": only its first cell (the start)
    # and its length (T_B,max) hold, the rest is chosen online (protocol.scout)
    route: str = "fixed"
    speed: int = 1  # the Supporter's motion model: at most this many 4-neighbour steps a tick

    def __post_init__(self) -> None:
        if len(self.more_seekers) >= MAX_TEAM or len(self.more_routes) >= MAX_TEAM:
            raise ValueError(f"a run has at most {MAX_TEAM} Seekers and {MAX_TEAM} Supporters")
        if self.mode not in MODES:
            raise ValueError(f"mode {self.mode!r} is not one of {', '.join(MODES)}")
        if self.walls not in WALLS:
            raise ValueError(f"walls {self.walls!r} is not one of {', '.join(WALLS)}")
        if self.method not in METHODS:
            raise ValueError(f"method {self.method!r} is not one of {', '.join(METHODS)}")
        if self.route not in ROUTES:
            raise ValueError(f"route {self.route!r} is not one of {', '.join(ROUTES)}")
        if not 1 <= self.speed <= MAX_SPEED:
            raise ValueError(f"speed {self.speed} is not in [1, {MAX_SPEED}] cells per tick")
        if self.route == "scout" and self.team:
            raise ValueError("the scout route is for one Seeker and one Supporter (not a team yet)")

    @property
    def t_max(self) -> int:
        """``T_B,max`` of Supporter 0 (the pair's); :meth:`helpers` for a team's tick."""
        return len(self.supporter_route)

    @property
    def seekers(self) -> tuple[SeekerSpec, ...]:
        """Every Seeker, by index (0 is the pair's Seeker)."""
        return (SeekerSpec(self.seeker_start, self.goal, self.seeker_window), *self.more_seekers)

    @property
    def routes(self) -> tuple[tuple[Cell, ...], ...]:
        """Every Supporter's route, by index (0 is the pair's Supporter)."""
        return (self.supporter_route, *self.more_routes)

    @property
    def supporters(self) -> int:
        """How many Supporters take part: K, or none in U mode."""
        return 0 if self.mode == "u" else len(self.routes)

    @property
    def team(self) -> bool:
        """More than one Seeker or more than one Supporter: robots are named with an index."""
        return bool(self.more_seekers or self.more_routes)

    @property
    def robots(self) -> tuple[str, ...]:
        """Every robot's name in keys (``seeker/0`` … ``supporter/K-1`` in a team, the bare
        roles in a pair), Seekers first."""
        seekers = [keys.robot("seeker", i, self.team) for i in range(len(self.seekers))]
        return (*seekers, *(keys.robot("supporter", j, self.team) for j in range(self.supporters)))

    @property
    def ticks_helped(self) -> int:
        """The ticks in which at least one Supporter senses and sends (the longest route)."""
        return max((len(r) for r in self.routes), default=0) if self.supporters else 0

    def helpers(self, tick: int) -> tuple[int, ...]:
        """The Supporters that sense and send at ``tick``: those whose route has not ended."""
        if self.mode == "u":
            return ()
        return tuple(j for j, r in enumerate(self.routes) if tick < len(r))

    @property
    def active_codebook(self) -> Codebook:
        """The codebook the Supporter picks from: Θ for AS, full resolution for FI."""
        return full_resolution(self.supporter_window) if self.mode == "fi" else self.codebook

    @property
    def active_lambda0(self) -> float:
        return 0.0 if self.mode == "fi" else self.lambda0
