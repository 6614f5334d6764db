"""Reachability on the true map: which cells a robot can drive between without an infeasible cell.

The Seeker moves UP, DOWN, LEFT, RIGHT (``protocol.grid.MOVES``) and a cell is feasible when its
value is at most ε (eq. ``cell_cost``), so two cells are mutually reachable when they lie in the
same 4-connected component of ``truth <= epsilon``. A scenario whose goal is in another
component could only be finished by driving through a wall; it is refused when it is loaded.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from .errors import ScenarioError

Cell = tuple[int, int]
FloatArray = npt.NDArray[np.float64]
Labels = npt.NDArray[np.int32]

_FOUR = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]])


def components(truth: FloatArray, epsilon: float) -> Labels:
    """Component label of every cell (0 on infeasible cells, 1.. on the 4-connected feasible
    components)."""
    labels, _ = ndimage.label(np.asarray(truth) <= epsilon, structure=_FOUR)
    return np.asarray(labels, dtype=np.int32)


def nearest_in(labels: Labels, label: int, cell: Cell) -> Cell:
    """The cell of component ``label`` nearest to ``cell`` (Euclidean; ties: first row-major)."""
    cells = np.argwhere(labels == label)
    d = (cells[:, 0] - cell[0]) ** 2 + (cells[:, 1] - cell[1]) ** 2
    r, c = cells[int(np.argmin(d))]
    return (int(r), int(c))


def check_reachable(
    labels: Labels, start: Cell, goal: Cell, where: str, what: str = "seeker.goal"
) -> None:
    """Raise a ScenarioError unless ``start`` and ``goal`` are in one feasible component; the
    message names both and the reachable cell nearest to the goal."""
    ls, lg = int(labels[start]), int(labels[goal])
    if ls and ls == lg:
        return
    if not ls:
        raise ScenarioError(f"{where}: seeker.start {list(start)} is on an infeasible cell")
    near = nearest_in(labels, ls, goal)
    raise ScenarioError(
        f"{where}: {what} {list(goal)} cannot be reached from seeker.start {list(start)} "
        f"through feasible cells of the true map; the nearest reachable goal is {list(near)}"
    )
