"""An exact incremental planner: LPA* from the goal, kept between replans, bounded by the start.

:func:`seeker.planner.plan` (the reference) runs Dijkstra from the goal over the grid and walks
the tie-break pointers from the start. Between two replans only the cells the Seeker sensed or
the decoder re-estimated change their cost, so :class:`IncrementalPlanner` keeps the cost-to-go
``g`` of every cell and repairs it after each change with Lifelong Planning A* (Koenig,
Likhachev, Furcy 2004) run on the reversed graph from the goal with a zero heuristic (key
``min(g, rhs)``), and walks the tie-break only along the path, comparing ``g`` of the path
cells' neighbours.

Why the paths are exactly the reference's, tie-breaking included:

1. *The same numbers.* ``rhs(n) = min over neighbours m of fl(g(m) + cost[m])``, the float sum
   scipy's Dijkstra forms when it relaxes the reversed edge ``m → n`` (weight ``cost[m]``). With
   positive costs the float Bellman equation ``d(n) = min_m fl(d(m) + cost[m])``, ``d(goal) = 0``
   has one solution (take the least value where two solutions differ: its minimising neighbour
   is strictly smaller, so both agree there, a contradiction), and Dijkstra's result is that
   solution, so a consistent cell's ``g`` is the reference's distance to the bit. ("Positive"
   means no sum rounds back to its first term, ``fl(d + c) > d``: with every cost ``≥ a`` this
   holds while distances stay below ``a·2⁵³``, ≈ 2·10¹⁴ for ``a = 0.025``.)
2. *Every cell the walk can compare is exact.* The search stops only when the start is
   consistent and the queue's least key exceeds ``L = g(start)·(1 + STOP_MARGIN) + STOP_MARGIN``.
   By LPA*'s invariant, a cell whose ``g`` is below the least key is consistent and exact; and a
   cell whose true distance is below it is too. So every cell with ``g < L`` holds its true
   distance, and every other cell has a true distance and a ``g`` both ``≥ L``.
3. *The walk.* At a path cell ``p`` (distance ≤ ``g(start)``), the best value
   ``cost(n) + dist(n)`` over its neighbours equals ``dist(p)``, and a neighbour within the tie
   tolerance of it has ``dist(n) < dist(p) + TIE_TOL·max(1, dist(p)) < L``: exact (2). A
   neighbour with ``g ≥ L`` is beyond the tolerance with its true distance too. So each step
   picks the same first move in ``MOVES`` order as the reference, which (with its own bound)
   compares the same values.

Costs come in as changes (:meth:`IncrementalPlanner.update`); the first :meth:`plan` runs one
full Dijkstra from the goal to start from, and so does a plan after a change of more than an
eighth of the cells (a full search is then cheaper than a repair; both give the same values).
That Dijkstra is the compiled :func:`seeker._kernels.dijkstra`, not scipy's, and gives scipy's
bits: with costs ``≥ 0`` and a float addition that is monotone (``a ≤ b ⇒ fl(a + c) ≤ fl(b + c)``,
``fl(a + c) ≥ a``), every exact Dijkstra settles each cell at the least, over the paths to the
goal, of the path's float sum accumulated from the goal (the usual proof goes through with
``≥`` for ``>``), a number that depends on the costs only, not on the queue or its ties; it is
also the float Bellman solution of (1). The repair's queue pops the least ``(key, cell)`` as the
``heapq`` list of tuples did, so even the cells it expands are the interpreted code's.

The state lives in numpy arrays (``cost``, ``g``, ``rhs`` and an indexed heap, one entry per
cell) and the loops (the repair, the vertex updates of :meth:`~IncrementalPlanner.update`, the
walk, the Dijkstra) are numba kernels in :mod:`seeker._kernels`, doing the same float operations
as the interpreted loops they replaced; :func:`seeker.planner.plan` (scipy) stays the reference
the tests compare with.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import numpy.typing as npt

from . import _kernels
from .planner import TIE_TOL, Plan

Cell = tuple[int, int]
FloatArray = npt.NDArray[np.float64]
IndexArray = npt.NDArray[np.int64]
# the search goes this far (relative and absolute) beyond the start's distance: above TIE_TOL
STOP_MARGIN = 1e-7
# when more than 1/RESTART_FRACTION of the cells change at once, start again from a full search
RESTART_FRACTION = 8


class IncrementalPlanner:
    """The Seeker's planner with state kept between replans (see the module docstring).

    ``cost`` is the initial cost map (2-D, positive, no NaN); :meth:`update` changes cells, and
    :meth:`plan` gives what :func:`seeker.planner.plan` gives on the current costs.
    """

    def __init__(self, cost: FloatArray, goal: Cell) -> None:
        if np.isnan(cost).any():
            raise ValueError("the cost map holds NaN; every cell needs a cost (see planning_cost)")
        rows, cols = int(cost.shape[0]), int(cost.shape[1])
        self.shape = (rows, cols)
        self.size = rows * cols
        if not (0 <= goal[0] < rows and 0 <= goal[1] < cols):
            raise ValueError(f"goal {goal} is off the {rows}x{cols} map")
        self.goal = goal
        self._goal = int(goal[0]) * cols + int(goal[1])
        self.cost: FloatArray = np.array(cost, dtype=np.float64).ravel()
        self.g: FloatArray = np.full(self.size, math.inf)
        self.rhs: FloatArray = np.full(self.size, math.inf)
        # the indexed heap of the inconsistent cells (see seeker._kernels)
        self._hkey: FloatArray = np.empty(self.size, dtype=np.float64)
        self._hid: IndexArray = np.empty(self.size, dtype=np.int64)
        self._pos: IndexArray = np.full(self.size, -1, dtype=np.int64)
        self._hsize: IndexArray = np.zeros(1, dtype=np.int64)
        self._fresh = True  # the next plan starts from a full search
        self.expanded = 0  # cells popped by the last repair (for tests and benchmarks)

    @property
    def queued(self) -> int:
        """The number of inconsistent cells waiting in the queue."""
        return int(self._hsize[0])

    def _start(self) -> None:
        """The first search: a full Dijkstra (every cell consistent, nothing queued)."""
        rows, cols = self.shape
        self.g = _kernels.dijkstra(self.cost, self._goal, rows, cols)
        self.rhs = self.g.copy()
        self._pos[self._hid[: self.queued]] = -1
        self._hsize[0] = 0
        self._fresh = False

    def update(self, cells: IndexArray, costs: FloatArray) -> None:
        """Set the cost of the flat ``cells`` to ``costs`` (an unchanged value costs nothing)."""
        cells = np.ascontiguousarray(cells, dtype=np.int64).reshape(-1)
        costs = np.ascontiguousarray(costs, dtype=np.float64).reshape(-1)
        if cells.size != costs.size:
            raise ValueError(f"{cells.size} cells but {costs.size} costs")
        bad = _kernels.check(cells, costs, self.size)
        if bad == 1:
            raise ValueError("the cost map holds NaN; every cell needs a cost (see planning_cost)")
        if bad == 2:
            raise ValueError(f"a cell index is off the map of {self.size} cells")
        if RESTART_FRACTION * cells.size > self.size:
            # most of a small map changed: one full search is cheaper than repairing it
            self._fresh = True
        if self._fresh:
            self.cost[cells] = costs
            return
        rows, cols = self.shape
        _kernels.update(
            cells, costs, self._goal, rows, cols, self.g, self.rhs, self.cost, *self._heap()
        )

    def _heap(self) -> tuple[FloatArray, IndexArray, IndexArray, IndexArray]:
        return self._hkey, self._hid, self._pos, self._hsize

    def plan(self, start: Cell) -> Plan:
        """Eq. ``path`` on the current costs: exactly :func:`seeker.planner.plan`'s result."""
        rows, cols = self.shape
        if not (0 <= start[0] < rows and 0 <= start[1] < cols):
            raise ValueError(f"start {start} is off the {rows}x{cols} map")
        if self._fresh:
            self._start()
        s = int(start[0]) * cols + int(start[1])
        g, rhs, cost = self.g, self.rhs, self.cost
        self.expanded = int(
            _kernels.repair(s, STOP_MARGIN, self._goal, rows, cols, g, rhs, cost, *self._heap())
        )
        if not math.isfinite(g[s]):
            raise ValueError(f"goal {self.goal} is unreachable from {start}")
        cells, total = _kernels.walk(s, self._goal, rows, cols, TIE_TOL, g, cost)
        if cells.size == 0:
            raise RuntimeError("path extraction did not terminate; costs must be positive")
        r, c = np.divmod(cells[1:], cols)
        return Plan((start, *zip(r.tolist(), c.tolist(), strict=True)), float(total))


@functools.cache
def load() -> None:
    """Every planner kernel loaded now (compiled once per machine, then read from numba's cache):
    :class:`seeker.agent.SeekerAgent` calls this when it is made, so a Seeker pays it while it
    sets up its run rather than in its first tick, where its peers are waiting for its Path.

    The map is large enough (9 cells) that one changed cell is repaired, not restarted from a
    full search, so the repair-side kernels are loaded too."""
    planner = IncrementalPlanner(np.ones((3, 3)), (2, 2))
    planner.plan((0, 0))
    planner.update(np.array([1], dtype=np.int64), np.array([2.0]))
    planner.plan((0, 0))
