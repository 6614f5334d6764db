"""Where the Supporter is, tick by tick, as the world (the authority) knows it.

A fixed route is known before the run. Under the scout route (``protocol.scout``) the Supporter
tells the world its next cell in a ``fly`` message after each abstraction but its route's last;
the world checks every one against the motion model (at most ``speed`` 4-neighbour steps, on
the map) and only then senses there. The world does not rerun the scout policy: it checks what
physics allows, not what the Supporter chose (the Seeker computes the same cells itself, and a
recording's replay checks both agree).
"""

from __future__ import annotations

from protocol import control
from protocol.config import RunConfig
from protocol.errors import DecodeError
from protocol.scout import reachable

Cell = tuple[int, int]


def expects_fly(cfg: RunConfig, tick: int) -> bool:
    """True when the Supporter owes a ``fly`` at tick ``tick`` (for tick ``tick + 1``)."""
    return cfg.route == "scout" and cfg.mode != "u" and tick + 1 < cfg.t_max


class Flight:
    """The Supporter's cells so far: the whole fixed route, or the scout's accepted moves."""

    def __init__(self, cfg: RunConfig) -> None:
        self.cfg = cfg
        fixed = cfg.route == "fixed"
        self.cells: list[Cell] = list(cfg.supporter_route if fixed else cfg.supporter_route[:1])
        self.fly_bytes = 0  # the fly messages accepted (simulation plane, not map bandwidth)
        self.flies = 0

    def at(self, tick: int) -> Cell:
        return self.cells[tick]

    def check(self, tick: int, payload: bytes) -> Cell:
        """The cell a ``fly`` sent at tick ``tick`` names, if the motion model allows it from the
        cell of ``tick``; else ``DecodeError`` naming the move and the limit."""
        m = control.decode(payload)
        if not isinstance(m, control.Fly) or m.tick != tick + 1:
            raise DecodeError(
                f"tick {tick}: expected the Supporter's fly to tick {tick + 1}, got {m}"
            )
        prev = self.cells[tick]
        if not reachable(prev, m.pos, self.cfg.speed, self.cfg.shape):
            raise DecodeError(
                f"tick {tick}: the Supporter cannot fly from {list(prev)} to {list(m.pos)} in one "
                f"tick (at most {self.cfg.speed} 4-neighbour steps, on the "
                f"{self.cfg.shape[0]}x{self.cfg.shape[1]} map)"
            )
        return m.pos

    def accept(self, tick: int, payload: bytes) -> Cell:
        """Check a ``fly`` of tick ``tick`` and make its cell the Supporter's at ``tick + 1``."""
        if len(self.cells) != tick + 1:
            raise DecodeError(f"tick {tick}: a second fly, or one out of order")
        pos = self.check(tick, payload)
        self.cells.append(pos)
        self.fly_bytes += len(payload)
        self.flies += 1
        return pos
