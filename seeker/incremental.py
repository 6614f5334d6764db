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
   solution, so a consistent cell's ``g`` is the reference's distance to the bit.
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
full scipy Dijkstra to start from, and so does a plan after a change of more than an eighth of
the cells (on a small map a full search is cheaper than a repair; both give the same values).
"""

from __future__ import annotations

import heapq
import math

import numpy as np
import numpy.typing as npt

from .planner import TIE_TOL, Plan, cost_to_go

Cell = tuple[int, int]
FloatArray = npt.NDArray[np.float64]
IndexArray = npt.NDArray[np.int64]
# the search goes this far (relative and absolute) beyond the start's distance: above TIE_TOL
STOP_MARGIN = 1e-7
# when more than 1/RESTART_FRACTION of the cells change at once, start again from a full search
RESTART_FRACTION = 8
_INF = math.inf


class IncrementalPlanner:
    """The Seeker's planner with state kept between replans (see the module docstring).

    ``cost`` is the initial cost map (2-D, positive, no NaN); :meth:`update` changes cells, and
    :meth:`plan` gives what :func:`seeker.planner.plan` gives on the current costs.
    """

    def __init__(self, cost: FloatArray, goal: Cell) -> None:
        if np.isnan(cost).any():
            raise ValueError("the cost map holds NaN; every cell needs a cost (see planning_cost)")
        self.shape = (int(cost.shape[0]), int(cost.shape[1]))
        self.goal = goal
        self._goal = goal[0] * self.shape[1] + goal[1]
        self._cost0: FloatArray | None = np.asarray(cost, dtype=np.float64)
        self.cost: list[float] = []
        self.g: list[float] = []
        self.rhs: list[float] = []
        self.heap: list[tuple[float, int]] = []
        self.expanded = 0  # cells popped by the last repair (for tests and benchmarks)

    def _start(self) -> None:
        """The first search: a full Dijkstra (every cell consistent, nothing queued)."""
        assert self._cost0 is not None
        cost0, self._cost0 = self._cost0, None
        self.cost = cost0.ravel().tolist()
        self.g = cost_to_go(cost0, self.goal).ravel().tolist()
        self.rhs = list(self.g)

    def update(self, cells: IndexArray, costs: FloatArray) -> None:
        """Set the cost of the flat ``cells`` to ``costs`` (an unchanged value costs nothing)."""
        if np.isnan(costs).any():
            raise ValueError("the cost map holds NaN; every cell needs a cost (see planning_cost)")
        if self._cost0 is None and RESTART_FRACTION * np.size(cells) > len(self.cost):
            # most of a small map changed: one full search is cheaper than repairing it
            self._cost0 = np.asarray(self.cost, dtype=np.float64).reshape(self.shape)
            self.heap = []
        if self._cost0 is not None:
            self._cost0.ravel()[cells] = costs
            return
        cost = self.cost
        for d, c in zip(np.asarray(cells).tolist(), np.asarray(costs).tolist(), strict=True):
            if cost[d] != c:
                cost[d] = c
                for n in self._neighbours(d):
                    self._update_vertex(n)

    def _neighbours(self, i: int) -> list[int]:
        rows, cols = self.shape
        r, c = divmod(i, cols)
        out = []
        if r > 0:
            out.append(i - cols)
        if r < rows - 1:
            out.append(i + cols)
        if c > 0:
            out.append(i - 1)
        if c < cols - 1:
            out.append(i + 1)
        return out

    def _update_vertex(self, n: int) -> None:
        if n == self._goal:
            return
        g, cost = self.g, self.cost
        best = _INF
        for m in self._neighbours(n):
            v = g[m] + cost[m]
            if v < best:
                best = v
        self.rhs[n] = best
        if g[n] != best:
            heapq.heappush(self.heap, (min(g[n], best), n))

    def _repair(self, start: int) -> None:
        """LPA*'s ComputeShortestPath, run until the bound of the module docstring holds.

        The hot loop of the planner: the neighbour updates are inlined (same arithmetic as
        :meth:`_update_vertex`)."""
        g, rhs, heap, cost = self.g, self.rhs, self.heap, self.cost
        rows, cols = self.shape
        goal = self._goal
        last = rows * cols - cols  # first cell of the last row
        push, pop = heapq.heappush, heapq.heappop
        expanded = 0
        while heap:
            key, i = heap[0]
            gi, ri = g[i], rhs[i]
            if gi == ri or key != (gi if gi < ri else ri):
                pop(heap)  # stale entry
                continue
            gs = g[start]
            if gs == rhs[start] and key > gs * (1.0 + STOP_MARGIN) + STOP_MARGIN:
                break
            pop(heap)
            expanded += 1
            if gi > ri:
                g[i] = ri
                todo: tuple[int, ...] = ()
            else:
                g[i] = _INF
                todo = (i,)
            c = i % cols
            if i >= cols:
                todo += (i - cols,)
            if i < last:
                todo += (i + cols,)
            if c > 0:
                todo += (i - 1,)
            if c < cols - 1:
                todo += (i + 1,)
            for n in todo:
                if n == goal:
                    continue
                cn = n % cols
                best = _INF
                if n >= cols:
                    v = g[n - cols] + cost[n - cols]
                    if v < best:
                        best = v
                if n < last:
                    v = g[n + cols] + cost[n + cols]
                    if v < best:
                        best = v
                if cn > 0:
                    v = g[n - 1] + cost[n - 1]
                    if v < best:
                        best = v
                if cn < cols - 1:
                    v = g[n + 1] + cost[n + 1]
                    if v < best:
                        best = v
                rhs[n] = best
                gn = g[n]
                if gn != best:
                    push(heap, (gn if gn < best else best, n))
        self.expanded = expanded

    def plan(self, start: Cell) -> Plan:
        """Eq. ``path`` on the current costs: exactly :func:`seeker.planner.plan`'s result."""
        if self._cost0 is not None:
            self._start()
        rows, cols = self.shape
        s = start[0] * cols + start[1]
        self._repair(s)
        g, cost = self.g, self.cost
        if not math.isfinite(g[s]):
            raise ValueError(f"goal {self.goal} is unreachable from {start}")
        path = [start]
        i, total = s, 0.0
        while i != self._goal:
            r, c = divmod(i, cols)
            # MOVES order: UP, DOWN, LEFT, RIGHT; off the map counts inf
            opts = (
                (i - cols, g[i - cols] + cost[i - cols]) if r > 0 else (-1, _INF),
                (i + cols, g[i + cols] + cost[i + cols]) if r < rows - 1 else (-1, _INF),
                (i - 1, g[i - 1] + cost[i - 1]) if c > 0 else (-1, _INF),
                (i + 1, g[i + 1] + cost[i + 1]) if c < cols - 1 else (-1, _INF),
            )
            best = min(v for _, v in opts)
            limit = best + TIE_TOL * max(1.0, best)
            i = next(n for n, v in opts if n >= 0 and v <= limit)
            path.append(divmod(i, cols))
            total += cost[i]
            if len(path) > rows * cols:
                raise RuntimeError("path extraction did not terminate; costs must be positive")
        return Plan(tuple(path), total)
