"""Compiled kernels of the incremental planner (:mod:`seeker.incremental`): numba, plain float64.

Every function here does, operation for operation, the float arithmetic the interpreted planner
did (``g[m] + cost[m]``, the tie limit ``best + TIE_TOL·max(1, best)``, the path total summed from
the start), compiled with ``@njit(cache=True)`` and without ``fastmath``: LLVM then neither
reassociates nor contracts a multiply and an add into an FMA, so the bits are IEEE's, the same as
numpy's and CPython's. Nothing here checks its arguments: :class:`IncrementalPlanner` validates
indices and costs before calling (an index off the map would read or write outside an array).

The grid is 4-connected and row-major with ``cols`` columns; a cell's neighbours are visited in
``MOVES`` order (UP, DOWN, LEFT, RIGHT). The priority queue is an indexed binary min-heap over
``(key, cell)`` (``key`` first, the cell index breaking ties): three arrays of one entry per cell
(``hkey``, ``hid``, and ``pos``, the heap slot of a cell or -1) and ``hsize[0]`` the number queued.
It holds each cell at most once; its pop order is a function of the queued set alone (the least
``(key, cell)``), which is the order ``heapq`` gave the lazy list of ``(key, cell)`` tuples it
replaces once its stale entries are skipped, so LPA* expands the same cells in the same order.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_INF = np.inf


@njit(cache=True)
def _less(k1: float, i1: int, k2: float, i2: int) -> bool:
    return k1 < k2 or (k1 == k2 and i1 < i2)


@njit(cache=True)
def _sift_up(hkey, hid, pos, j):
    k, i = hkey[j], hid[j]
    while j > 0:
        p = (j - 1) >> 1
        if not _less(k, i, hkey[p], hid[p]):
            break
        hkey[j], hid[j] = hkey[p], hid[p]
        pos[hid[j]] = j
        j = p
    hkey[j], hid[j] = k, i
    pos[i] = j


@njit(cache=True)
def _sift_down(hkey, hid, pos, size, j):
    k, i = hkey[j], hid[j]
    while True:
        c = 2 * j + 1
        if c >= size:
            break
        if c + 1 < size and _less(hkey[c + 1], hid[c + 1], hkey[c], hid[c]):
            c += 1
        if not _less(hkey[c], hid[c], k, i):
            break
        hkey[j], hid[j] = hkey[c], hid[c]
        pos[hid[j]] = j
        j = c
    hkey[j], hid[j] = k, i
    pos[i] = j


@njit(cache=True)
def _heap_set(hkey, hid, pos, hsize, n, key):
    """Queue cell ``n`` with ``key``, or move it there if it is queued already."""
    j = pos[n]
    if j < 0:
        j = hsize[0]
        hsize[0] = j + 1
        hkey[j], hid[j] = key, n
        pos[n] = j
        _sift_up(hkey, hid, pos, j)
    elif key != hkey[j]:
        hkey[j] = key
        _sift_up(hkey, hid, pos, j)
        _sift_down(hkey, hid, pos, hsize[0], pos[n])


@njit(cache=True)
def _heap_remove(hkey, hid, pos, hsize, n):
    j = pos[n]
    if j < 0:
        return
    pos[n] = -1
    last = hsize[0] - 1
    hsize[0] = last
    if j == last:
        return
    moved = hid[last]
    hkey[j], hid[j] = hkey[last], moved
    pos[moved] = j
    _sift_up(hkey, hid, pos, j)
    _sift_down(hkey, hid, pos, last, pos[moved])


@njit(cache=True)
def _pop(hkey, hid, pos, hsize):
    n = hid[0]
    _heap_remove(hkey, hid, pos, hsize, n)
    return n


@njit(cache=True)
def _update_vertex(n, goal, rows, cols, g, rhs, cost, hkey, hid, pos, hsize):
    """LPA*'s UpdateVertex: ``rhs(n) = min over neighbours m of g(m) + cost(m)``, queued by
    ``min(g, rhs)`` while inconsistent."""
    if n == goal:
        return
    best = _INF
    c = n % cols
    if n >= cols:
        v = g[n - cols] + cost[n - cols]
        if v < best:
            best = v
    if n < rows * cols - cols:
        v = g[n + cols] + cost[n + cols]
        if v < best:
            best = v
    if c > 0:
        v = g[n - 1] + cost[n - 1]
        if v < best:
            best = v
    if c < cols - 1:
        v = g[n + 1] + cost[n + 1]
        if v < best:
            best = v
    rhs[n] = best
    gn = g[n]
    if gn != best:
        _heap_set(hkey, hid, pos, hsize, n, gn if gn < best else best)
    else:
        _heap_remove(hkey, hid, pos, hsize, n)


@njit(cache=True)
def _update_around(d, goal, rows, cols, g, rhs, cost, hkey, hid, pos, hsize):
    """UpdateVertex on the neighbours of ``d`` (whose cost or ``g`` changed), in MOVES order."""
    c = d % cols
    if d >= cols:
        _update_vertex(d - cols, goal, rows, cols, g, rhs, cost, hkey, hid, pos, hsize)
    if d < rows * cols - cols:
        _update_vertex(d + cols, goal, rows, cols, g, rhs, cost, hkey, hid, pos, hsize)
    if c > 0:
        _update_vertex(d - 1, goal, rows, cols, g, rhs, cost, hkey, hid, pos, hsize)
    if c < cols - 1:
        _update_vertex(d + 1, goal, rows, cols, g, rhs, cost, hkey, hid, pos, hsize)


@njit(cache=True)
def update(cells, costs, goal, rows, cols, g, rhs, cost, hkey, hid, pos, hsize):
    """Set ``cost[cells[k]] = costs[k]`` in order; each real change updates the neighbours."""
    for k in range(cells.size):
        d = cells[k]
        if cost[d] != costs[k]:
            cost[d] = costs[k]
            _update_around(d, goal, rows, cols, g, rhs, cost, hkey, hid, pos, hsize)


@njit(cache=True)
def repair(start, margin, goal, rows, cols, g, rhs, cost, hkey, hid, pos, hsize):
    """LPA*'s ComputeShortestPath until ``start`` is consistent and the least key exceeds
    ``g(start)·(1 + margin) + margin``. Returns the number of cells expanded."""
    expanded = 0
    while hsize[0] > 0:
        key = hkey[0]
        gs = g[start]
        if gs == rhs[start] and key > gs * (1.0 + margin) + margin:
            break
        i = _pop(hkey, hid, pos, hsize)
        expanded += 1
        if g[i] > rhs[i]:
            g[i] = rhs[i]
        else:
            g[i] = _INF
            _update_vertex(i, goal, rows, cols, g, rhs, cost, hkey, hid, pos, hsize)
        _update_around(i, goal, rows, cols, g, rhs, cost, hkey, hid, pos, hsize)
    return expanded


@njit(cache=True)
def dijkstra(cost, goal, rows, cols):
    """Every cell's cost-to-go: ``d(goal) = 0`` and ``d(n) = min over neighbours m of
    d(m) + cost[m]`` (``inf`` where the goal cannot be reached), by Dijkstra from the goal."""
    size = rows * cols
    dist = np.full(size, _INF)
    hkey = np.empty(size)
    hid = np.empty(size, np.int64)
    pos = np.full(size, -1, np.int64)
    hsize = np.zeros(1, np.int64)
    dist[goal] = 0.0
    _heap_set(hkey, hid, pos, hsize, goal, 0.0)
    last = size - cols
    while hsize[0] > 0:
        n = _pop(hkey, hid, pos, hsize)
        v = dist[n] + cost[n]  # entering n from any of its neighbours
        c = n % cols
        if n >= cols and v < dist[n - cols]:
            dist[n - cols] = v
            _heap_set(hkey, hid, pos, hsize, n - cols, v)
        if n < last and v < dist[n + cols]:
            dist[n + cols] = v
            _heap_set(hkey, hid, pos, hsize, n + cols, v)
        if c > 0 and v < dist[n - 1]:
            dist[n - 1] = v
            _heap_set(hkey, hid, pos, hsize, n - 1, v)
        if c < cols - 1 and v < dist[n + 1]:
            dist[n + 1] = v
            _heap_set(hkey, hid, pos, hsize, n + 1, v)
    return dist


@njit(cache=True)
def walk(start, goal, rows, cols, tie_tol, g, cost):
    """The tie-break walk from ``start``: at each cell the first move in MOVES order whose
    ``g(next) + cost(next)`` is within ``tie_tol·max(1, best)`` of the best. Returns the flat
    cells from the start to the goal and the sum of the costs entered, or an empty array when
    the walk finds no move or exceeds ``rows·cols`` cells (neither can happen with positive
    costs and a finite ``g(start)``)."""
    size = rows * cols
    path = np.empty(min(size, 4 * (rows + cols)) + 1, np.int64)
    path[0] = start
    k = 1
    total = 0.0
    i = start
    while i != goal:
        c = i % cols
        v0 = g[i - cols] + cost[i - cols] if i >= cols else _INF
        v1 = g[i + cols] + cost[i + cols] if i < size - cols else _INF
        v2 = g[i - 1] + cost[i - 1] if c > 0 else _INF
        v3 = g[i + 1] + cost[i + 1] if c < cols - 1 else _INF
        best = min(min(v0, v1), min(v2, v3))
        limit = best + tie_tol * max(1.0, best)
        if i >= cols and v0 <= limit:
            i = i - cols
        elif i < size - cols and v1 <= limit:
            i = i + cols
        elif c > 0 and v2 <= limit:
            i = i - 1
        elif c < cols - 1 and v3 <= limit:
            i = i + 1
        else:
            return path[:0], total  # no finite move (unreachable with a finite g(start))
        if k >= size:
            return path[:0], total
        if k == path.size:
            grown = np.empty(min(size, 2 * k) + 1, np.int64)
            grown[:k] = path
            path = grown
        path[k] = i
        k += 1
        total += cost[i]
    return path[:k], total
