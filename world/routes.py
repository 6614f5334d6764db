"""Supporter routes: explicit move strings and the four route families of the experiments.

A route is the list of cells the Supporter occupies at ticks ``0 .. T_B,max − 1``; consecutive
cells are 4-neighbours. The Supporter flies, so a route may cross obstacles, but it stays on the
map.

Route families (our reading of "a random initial position selects one of four route families"):
the family is the sector of the start relative to the map centre — north, south, west or east,
split along the diagonals. The Supporter flies from its start straight across the map, away from
its sector (north → south, south → north, west → east, east → west), and when the next cell would
leave the map's ``margin`` it turns 90° clockwise and continues.
"""

from __future__ import annotations

from .errors import ScenarioError

Cell = tuple[int, int]
MOVE_CODES = {"U": (-1, 0), "D": (1, 0), "L": (0, -1), "R": (0, 1)}
FAMILY_NAMES = ("southward", "northward", "eastward", "westward")
_HEADING = {0: (1, 0), 1: (-1, 0), 2: (0, 1), 3: (0, -1)}


def route_from_moves(start: Cell, moves: str) -> list[Cell]:
    """The cells visited from ``start`` following a string of ``U``/``D``/``L``/``R`` moves."""
    cells = [start]
    for i, m in enumerate(moves.strip().upper()):
        if m not in MOVE_CODES:
            raise ScenarioError(
                f"supporter.route: move {i} is {m!r}; use only U, D, L, R (one cell per tick)"
            )
        dr, dc = MOVE_CODES[m]
        cells.append((cells[-1][0] + dr, cells[-1][1] + dc))
    return cells


def route_family(start: Cell, shape: tuple[int, int]) -> int:
    """Index into ``FAMILY_NAMES`` of the family a start position selects."""
    dr = start[0] - (shape[0] - 1) / 2
    dc = start[1] - (shape[1] - 1) / 2
    if abs(dr) >= abs(dc):
        return 0 if dr < 0 else 1
    return 2 if dc < 0 else 3


def family_route(start: Cell, shape: tuple[int, int], length: int, margin: int = 3) -> list[Cell]:
    """``length`` cells of the route family selected by ``start`` (see the module docstring)."""
    rows, cols = shape
    # the turning box: ``margin`` cells inside the map, widened to contain the start
    lo_r, hi_r = min(margin, start[0]), max(rows - 1 - margin, start[0])
    lo_c, hi_c = min(margin, start[1]), max(cols - 1 - margin, start[1])
    dr, dc = _HEADING[route_family(start, shape)]
    cells = [start]
    while len(cells) < length:
        r, c = cells[-1]
        for _ in range(4):
            nr, nc = r + dr, c + dc
            if lo_r <= nr <= hi_r and lo_c <= nc <= hi_c:
                break
            dr, dc = dc, -dr  # clockwise on screen (row down): S -> W -> N -> E
        else:
            nr, nc = r, c  # a map too small to move in: hover
        cells.append((nr, nc))
    return cells
