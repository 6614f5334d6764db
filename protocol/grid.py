"""The grid everybody agrees on: the moves U and the cell cost (eq. ``cell_cost``).

The world charges the true cost of every cell the Seeker enters with it; the Seeker plans with
it. It lives in ``protocol`` because both sides must use the same definition.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

Cell = tuple[int, int]
FloatArray = npt.NDArray[np.float64]

# (d_row, d_col) of UP, DOWN, LEFT, RIGHT: also the 2-bit move codes 0..3 on the wire
MOVES: tuple[Cell, ...] = ((-1, 0), (1, 0), (0, -1), (0, 1))
MOVE_NAMES = ("UP", "DOWN", "LEFT", "RIGHT")
# the planner's tie tolerance (relative above 1): here because the world bounds ``planner.a``
# by it (world/bounds.py: min_a) and may import only ``protocol``
TIE_TOL = 1e-9


def cell_cost(x: FloatArray, a: float, eps: float, n: int | None = None) -> FloatArray:
    """Eq. ``cell_cost``: ``x + a`` on feasible cells (``x ≤ ε``), ``N (ε + a)`` elsewhere.

    ``N`` is the map's number of cells: ``x.size``, or ``n`` when ``x`` holds a few cells of it.
    """
    return np.where(x <= eps, x + a, (x.size if n is None else n) * (eps + a))
