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


def cell_cost(x: FloatArray, a: float, eps: float) -> FloatArray:
    """Eq. ``cell_cost``: ``x + a`` on feasible cells (``x ≤ ε``), ``N (ε + a)`` elsewhere."""
    return np.where(x <= eps, x + a, x.size * (eps + a))
