"""The scout route: the Supporter's next cell, chosen online from what both robots know.

Rules of this file (they make the route part of the shared contract, like the decoder):

1. The next cell depends only on what the Seeker and the Supporter both hold exactly: the path
   π*_t the Seeker sent at tick ``t``, the Seeker's ``known`` mask after the abstraction of
   tick ``t`` (the Supporter's mirror is that very mask), and the Supporter's past positions
   (hence the cells its windows covered). Never a sensed value: the Seeker does not have them.
2. So both robots run :class:`Scout` on the same inputs and get the same cell; the position
   never travels to the Seeker, and the ``n_θ`` law is unchanged (docs/protocol.md). The
   Supporter still tells the *world* where it goes (the ``fly`` message): the world is the
   authority that checks the move against the motion model and senses there.
3. Deterministic and sans-IO: numpy in, a cell out; every tie broken by a fixed order.

The policy (docs/results.md, "The scout route", measured against its alternatives): take the
cells of π*_t ahead of the Seeker (``path[1:]``) and find the first one that neither robot has
sensed (not ``known`` to the Seeker, not in any window the Supporter has had); aim ``lead``
path cells beyond it (:func:`lead_for`: one window side, so the window covers the way after
it), or at the path's last cell when the path is shorter; with nothing unsensed on the path,
aim at its last cell.
Then fly up to ``speed`` 4-neighbour steps towards the aim (the axis with the larger distance
first, rows on a tie), over obstacles, never leaving the map (the aim is on it).

Teams (issue 21): supporter ``j`` would skip the path cells inside the windows that the aims of
supporters ``0..j-1`` (computed first, from the same shared inputs) will cover, so scouts
spread along the Seeker's way instead of chasing the same cells; :func:`next_cell` takes those
cells as ``claimed``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .window import window_cells

Cell = tuple[int, int]
BoolArray = npt.NDArray[np.bool_]
ROUTES = ("fixed", "scout")
MAX_SPEED = 64  # cells per tick: a bound on the motion model a scenario may set


def lead_for(window: int) -> int:
    """How many path cells beyond the first unsensed one the scout aims: one window side, so its
    window covers the way from about half a window past that cell onwards. The cells just ahead
    the Seeker measures itself a tick or two later; a wall further on is what makes it turn early
    (measured against 0, half a window and an intercepting aim: docs/results.md)."""
    return window


def aim(
    path: Sequence[Cell],
    known: BoolArray,
    sensed: BoolArray,
    shape: tuple[int, int],
    lead: int,
    claimed: BoolArray | None = None,
) -> Cell:
    """The path cell the scout heads for (module docstring); ``path[0]`` is the Seeker."""
    if len(path) <= 1:
        return path[0]
    cells = np.asarray(path[1:], dtype=np.int64)
    flat = cells[:, 0] * shape[1] + cells[:, 1]
    open_ = ~known[flat] & ~sensed[flat]
    if claimed is not None:
        open_ &= ~claimed[flat]
    first = np.flatnonzero(open_)
    if first.size == 0:
        return path[-1]
    i = min(int(first[0]) + lead, len(cells) - 1)
    return (int(cells[i, 0]), int(cells[i, 1]))


def fly(prev: Cell, target: Cell, speed: int) -> Cell:
    """Up to ``speed`` 4-neighbour steps from ``prev`` towards ``target`` (the axis with the
    larger distance first, rows on a tie): the motion model's reach, no further."""
    r, c = prev
    for _ in range(speed):
        dr, dc = target[0] - r, target[1] - c
        if dr == 0 and dc == 0:
            break
        if abs(dr) >= abs(dc):
            r += 1 if dr > 0 else -1
        else:
            c += 1 if dc > 0 else -1
    return (r, c)


def next_cell(
    prev: Cell,
    path: Sequence[Cell],
    known: BoolArray,
    sensed: BoolArray,
    shape: tuple[int, int],
    window: int,
    speed: int,
    claimed: BoolArray | None = None,
) -> Cell:
    """The scout's cell at tick ``t + 1`` from its cell ``prev`` at ``t`` (module docstring)."""
    return fly(prev, aim(path, known, sensed, shape, lead_for(window), claimed), speed)


def reachable(prev: Cell, new: Cell, speed: int, shape: tuple[int, int]) -> bool:
    """The motion model: at most ``speed`` 4-neighbour steps (Manhattan), on the map."""
    inside = 0 <= new[0] < shape[0] and 0 <= new[1] < shape[1]
    return inside and abs(new[0] - prev[0]) + abs(new[1] - prev[1]) <= speed


@dataclass
class Scout:
    """The Supporter's positions under the scout route, as either robot computes them.

    ``positions[t]`` is its cell at tick ``t``; ``sensed`` marks every cell its windows covered
    so far. :meth:`advance` appends tick ``t + 1``'s cell from π*_t and the Seeker's ``known``
    mask after the abstraction of tick ``t``.
    """

    shape: tuple[int, int]
    window: int
    speed: int
    positions: list[Cell]
    sensed: BoolArray = field(init=False)

    def __post_init__(self) -> None:
        self.sensed = np.zeros(self.shape[0] * self.shape[1], dtype=bool)
        for p in self.positions:
            self.sensed[window_cells(p, self.window, self.shape)] = True

    def advance(self, path: Sequence[Cell], known: BoolArray) -> Cell:
        nxt = next_cell(
            self.positions[-1], path, known, self.sensed, self.shape, self.window, self.speed
        )
        self.positions.append(nxt)
        self.sensed[window_cells(nxt, self.window, self.shape)] = True
        return nxt
