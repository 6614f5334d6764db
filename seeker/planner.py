"""The Seeker's path planner: cell cost (eq. ``cell_cost``) and the optimal path (eq. ``path``).

The graph is the 4-connected grid (U = {UP, DOWN, LEFT, RIGHT}). Entering a cell costs
``c_ε(p) = x_p + a`` if ``x_p ≤ ε`` and ``N (ε + a)`` otherwise, so an infeasible cell is used
only when no feasible path exists. A path's cost is the sum over the cells it enters (the start
cell is already paid for).

Tie-breaking is explicit and deterministic: distances to the goal come from scipy's compiled
Dijkstra; the path is then walked from the start, taking at each cell the first move, in the
order UP, DOWN, LEFT, RIGHT, whose ``cost(next) + dist(next)`` is within ``TIE_TOL`` of the best.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from protocol.grid import MOVES, TIE_TOL, cell_cost

__all__ = [
    "MOVES",
    "Plan",
    "cell_cost",
    "cost_to_go",
    "move_of",
    "moves_of",
    "path_cost",
    "plan",
    "planning_cost",
]

Cell = tuple[int, int]
FloatArray = npt.NDArray[np.float64]


def planning_cost(
    x: FloatArray,
    known: npt.NDArray[np.bool_],
    a: float,
    eps: float,
    walls: str = "measured",
    n: int | None = None,
) -> FloatArray:
    """The cost the Seeker plans with: eq. ``cell_cost``, with infeasible cells in two tiers.

    The paper gives every infeasible cell the same ``N (ε + a)``, so when the estimate leaves no
    ε-feasible path (a coarse block whose mean is above ε over a free corridor), a wall the
    Seeker has *measured* and a cell it only *estimates* infeasible cost the same, and it may
    drive through the wall. We keep the paper's cost for estimated cells and multiply it by
    ``N`` for cells known exactly to be infeasible, so the Seeker first goes to look at the
    uncertain ones. With no known infeasible cell on the best path this is the paper's planner.
    ``walls = "paper"`` is the paper's cost exactly (scenario ``[planner] walls``).
    ``n`` is the map's number of cells (``x.size`` by default), so ``x`` may be a few cells of it.
    """
    n = x.size if n is None else n
    cost = cell_cost(x, a, eps, n)
    if walls == "paper":
        return cost
    return np.where(known & (x > eps), cost * n, cost)


@lru_cache(maxsize=16)
def _reversed_grid(
    rows: int, cols: int
) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.int32], npt.NDArray[np.int64]]:
    """CSR structure (indptr, indices, degree) of the 4-neighbour grid: row ``d`` lists the
    neighbours of cell ``d``, in increasing order."""
    idx = np.arange(rows * cols).reshape(rows, cols)
    pairs = [
        (idx[1:, :], idx[:-1, :]),
        (idx[:-1, :], idx[1:, :]),
        (idx[:, 1:], idx[:, :-1]),
        (idx[:, :-1], idx[:, 1:]),
    ]
    frm = np.concatenate([p[0].ravel() for p in pairs])
    to = np.concatenate([p[1].ravel() for p in pairs])
    order = np.lexsort((to, frm))
    degree = np.bincount(frm, minlength=rows * cols)
    # int32: the index type scipy's graph routines use, so they take the arrays without a copy
    indptr = np.concatenate(([0], np.cumsum(degree))).astype(np.int32)
    return indptr, to[order].astype(np.int32), degree


def cost_to_go(cost: FloatArray, goal: Cell, limit: float = np.inf) -> FloatArray:
    """For every cell, the least cost of the cells entered on a path from it to ``goal``
    (``inf`` where that exceeds ``limit``: Dijkstra stops there)."""
    rows, cols = cost.shape
    indptr, indices, degree = _reversed_grid(rows, cols)
    flat = cost.ravel()
    # reversed graph: an edge d -> n for each neighbour n, weighted by the cost of entering d
    # (the forward edge n -> d), so every entry of row d is cost[d]
    g = sp.csr_matrix((np.repeat(flat, degree), indices, indptr), shape=(flat.size, flat.size))
    dist = dijkstra(g, directed=True, indices=goal[0] * cols + goal[1], limit=limit)
    return np.asarray(dist, dtype=np.float64).reshape(rows, cols)


@dataclass(frozen=True, slots=True)
class Plan:
    """An optimal path (cells from the start to the goal inclusive) and its cost."""

    path: tuple[Cell, ...]
    cost: float


def plan(cost: FloatArray, start: Cell, goal: Cell, via: tuple[Cell, ...] | None = None) -> Plan:
    """Eq. ``path``: the least-cost 4-connected path from ``start`` to ``goal``.

    ``via`` may give any path from ``start`` to ``goal`` (e.g. the rest of the previous plan):
    its cost bounds ``dist(start)``, so Dijkstra can stop there. Every cell the walk below can
    choose is within that bound (by at most the tie tolerance, which the margin covers), so the
    result is the same as without it, only faster.
    """
    if np.isnan(cost).any():
        raise ValueError("the cost map holds NaN; every cell needs a cost (see planning_cost)")
    limit = np.inf
    if via is not None and via[0] == start and via[-1] == goal:
        limit = path_cost(cost, via) * (1 + 1e-6) + 1e-6
    dist = cost_to_go(cost, goal, limit)
    rows, cols = cost.shape
    if not np.isfinite(dist[start]):
        raise ValueError(f"goal {goal} is unreachable from {start}")
    nxt = _next_cells(cost, dist).ravel().tolist()
    path = [start]
    i, g = start[0] * cols + start[1], goal[0] * cols + goal[1]
    total = 0.0
    flat = cost.ravel()
    while i != g:
        i = nxt[i]
        path.append(divmod(i, cols))
        total += float(flat[i])
        if len(path) > rows * cols:
            raise RuntimeError("path extraction did not terminate; costs must be positive")
    return Plan(tuple(path), total)


def _next_cells(cost: FloatArray, dist: FloatArray) -> npt.NDArray[np.int64]:
    """For every cell, the flat index of the neighbour the walk takes: the first move, in the
    order of ``MOVES``, whose ``cost(next) + dist(next)`` is within ``TIE_TOL`` of the best
    (computed for the whole grid at once; the walk then only follows these pointers)."""
    rows, cols = cost.shape
    nb, inside = _neighbours(rows, cols)
    value = np.append(cost.ravel() + dist.ravel(), np.inf)  # index rows*cols: off the map
    opts = value[nb]
    best = opts.min(axis=0)
    take = np.argmax(inside & (opts <= best + TIE_TOL * np.maximum(1.0, best)), axis=0)
    return nb[take, np.arange(rows * cols)]


@lru_cache(maxsize=16)
def _neighbours(rows: int, cols: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.bool_]]:
    """Flat index of each cell's neighbour in each of ``MOVES`` (``rows*cols`` off the map)."""
    r, c = np.divmod(np.arange(rows * cols), cols)
    nb = np.empty((len(MOVES), rows * cols), dtype=np.int64)
    for k, (dr, dc) in enumerate(MOVES):
        ok = (r + dr >= 0) & (r + dr < rows) & (c + dc >= 0) & (c + dc < cols)
        nb[k] = np.where(ok, (r + dr) * cols + (c + dc), rows * cols)
    return nb, nb < rows * cols


def path_cost(cost: FloatArray, path: tuple[Cell, ...] | list[Cell]) -> float:
    """Cost of the cells a path enters (eq. ``acc_cost`` when ``cost`` is the true cost)."""
    return float(sum(cost[p] for p in path[1:]))


def move_of(a: Cell, b: Cell) -> int:
    """Index in ``MOVES`` of the step from ``a`` to the neighbouring cell ``b``."""
    return MOVES.index((b[0] - a[0], b[1] - a[1]))


# the index in MOVES of each step (dr, dc), at (dr + 1) * 3 + (dc + 1); −1: not a move
_MOVE_CODE = np.full(9, -1, dtype=np.int64)
for _i, (_dr, _dc) in enumerate(MOVES):
    _MOVE_CODE[(_dr + 1) * 3 + (_dc + 1)] = _i


def moves_of(path: tuple[Cell, ...]) -> tuple[int, ...]:
    """:func:`move_of` of every step of ``path``, in one pass (a path on a large map is
    hundreds of cells long and is encoded every tick)."""
    if len(path) < 2:
        return ()
    cells = np.asarray(path, dtype=np.int64)
    step = np.diff(cells, axis=0)
    ok = (np.abs(step) <= 1).all(axis=1)
    code = np.where(ok, _MOVE_CODE[(step[:, 0] + 1) * 3 + (step[:, 1] + 1) * ok], -1)
    if (code < 0).any():
        at = int(np.flatnonzero(code < 0)[0])
        raise ValueError(f"path step {at} from {path[at]} to {path[at + 1]} is not a move")
    return tuple(code.tolist())
