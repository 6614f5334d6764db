"""The parameters both robots share for one run (sent by the world at the handshake)."""

from __future__ import annotations

from dataclasses import dataclass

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


@dataclass(frozen=True, slots=True)
class RunConfig:
    """What the Seeker and the Supporter both know before tick 0."""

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
    # "fixed": the Supporter flies ``supporter_route``; "scout": only its first cell (the start)
    # and its length (T_B,max) hold, the rest is chosen online (protocol.scout)
    route: str = "fixed"
    speed: int = 1  # the Supporter's motion model: at most this many 4-neighbour steps a tick

    def __post_init__(self) -> None:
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

    @property
    def t_max(self) -> int:
        return len(self.supporter_route)

    @property
    def active_codebook(self) -> Codebook:
        """The codebook the Supporter picks from: Θ for AS, full resolution for FI."""
        return full_resolution(self.supporter_window) if self.mode == "fi" else self.codebook

    @property
    def active_lambda0(self) -> float:
        return 0.0 if self.mode == "fi" else self.lambda0
