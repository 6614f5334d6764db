"""Compiled kernels of the incremental planner (:mod:`seeker.incremental`): numba, plain float64.

Every function here does, operation for operation, the float arithmetic the interpreted planner
did (``g[m] + cost[m]``, the tie limit ``best + TIE_TOL·max(1, best)``, the path total summed from
the start), compiled with ``@njit(cache=True)`` and without ``fastmath``: LLVM then neither
reassociates nor contracts a multiply and an add into an FMA, so the bits are IEEE's, the same as
numpy's and CPython's (the tests compare the bits with scipy's Dijkstra and with the reference
walk). Only :func:`check` checks arguments: :class:`IncrementalPlanner` calls it before handing
indices to the others (an index off the map would read or write outside an array).

The grid is 4-connected and row-major with ``cols`` columns; a cell's neighbours are visited in
``MOVES`` order (UP, DOWN, LEFT, RIGHT). The priority queue is an indexed binary min-heap over
``(key, cell)`` (``key`` first, the cell index breaking ties): three arrays of one entry per cell
(``hkey``, ``hid``, and ``pos``, the heap slot of a cell or -1) and the number queued, ``hn``,
which the helpers take and return as a scalar (between calls it is kept in ``hsize[0]``: a
scalar in a register, not an array element, is what makes the loops fast).
It holds each cell at most once; its pop order is a function of the queued set alone (the least
``(key, cell)``), which is the order ``heapq`` gave the lazy list of ``(key, cell)`` tuples it
replaces once its stale entries are skipped, so LPA* expands the same cells in the same order.

Compile time is part of a first run (every kernel here and in :mod:`protocol._dual` and
:mod:`protocol.grouping` is compiled once per install, then read from numba's cache), so two
habits keep it short. A kernel never passes a literal constant to another kernel (``0``, ``-1``):
numba types it as ``Literal[int]`` on its first pass and compiles the callee once for that type
and again for ``int64``; ``np.int64(0)`` is an ``int64`` from the start. And no array slice is
assigned from an array (``a[:k] = b``): its shape check compiles numba's string formatting for
the error message, seconds on its own. Both measured on the planner, the decoder's bookkeeping
and its dual solver together: 19.4 s of CPU to compile before, 12.9 s after.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_INF = np.inf


@njit(cache=True)
def _place(hkey, hid, pos, hn, j, k, i):
    """Put ``(k, i)`` into the hole at slot ``j`` of the heap of ``hn`` entries, sifting it up or
    down to where the heap order holds."""
    while j > 0:
        p = (j - 1) >> 1
        if not (k < hkey[p] or (k == hkey[p] and i < hid[p])):
            break
        hkey[j] = hkey[p]
        hid[j] = hid[p]
        pos[hid[j]] = j
        j = p
    while True:
        c = 2 * j + 1
        if c >= hn:
            break
        if c + 1 < hn and (
            hkey[c + 1] < hkey[c] or (hkey[c + 1] == hkey[c] and hid[c + 1] < hid[c])
        ):
            c += 1
        if not (hkey[c] < k or (hkey[c] == k and hid[c] < i)):
            break
        hkey[j] = hkey[c]
        hid[j] = hid[c]
        pos[hid[j]] = j
        j = c
    hkey[j] = k
    hid[j] = i
    pos[i] = j


@njit(cache=True)
def _queue(hkey, hid, pos, hn, n, key):
    """Queue cell ``n`` with ``key`` (or re-key it); returns the new size."""
    j = pos[n]
    if j < 0:
        _place(hkey, hid, pos, hn + 1, hn, key, n)
        return hn + 1
    _place(hkey, hid, pos, hn, j, key, n)
    return hn


@njit(cache=True)
def _dequeue(hkey, hid, pos, hn, n):
    """Take cell ``n`` out of the queue if it is there; returns the new size."""
    j = pos[n]
    if j < 0:
        return hn
    pos[n] = -1
    hn -= 1
    if j < hn:
        _place(hkey, hid, pos, hn, j, hkey[hn], hid[hn])
    return hn


@njit(cache=True)
def _around(i, cols, last, todo, nt):
    """Append the neighbours of ``i`` to ``todo[nt:]`` in MOVES order; returns the new count."""
    c = i % cols
    if i >= cols:
        todo[nt] = i - cols
        nt += 1
    if i < last:
        todo[nt] = i + cols
        nt += 1
    if c > 0:
        todo[nt] = i - 1
        nt += 1
    if c < cols - 1:
        todo[nt] = i + 1
        nt += 1
    return nt


@njit(cache=True)
def _revise(todo, nt, goal, cols, last, g, rhs, cost, hkey, hid, pos, hn):
    """LPA*'s UpdateVertex on ``todo[:nt]`` in order: ``rhs(n) = min over neighbours m of
    g(m) + cost(m)``, queued by ``min(g, rhs)`` while inconsistent. Returns the queue's size.

    :func:`update` calls it once for all its cells (a call per cell, with its arrays, is slow).
    """
    for t in range(nt):
        n = todo[t]
        if n == goal:
            continue
        best = _INF
        c = n % cols
        if n >= cols:
            v = g[n - cols] + cost[n - cols]
            if v < best:
                best = v
        if n < last:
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
        if gn == best:
            hn = _dequeue(hkey, hid, pos, hn, n)  # consistent: out of the queue
            continue
        hn = _queue(hkey, hid, pos, hn, n, gn if gn < best else best)
    return hn


@njit(cache=True)
def check(cells, costs, size):
    """0 if every cell is on the map and every cost a number, 1 for a NaN, 2 for a cell off it."""
    for k in range(cells.size):
        if costs[k] != costs[k]:
            return 1
        if cells[k] < 0 or cells[k] >= size:
            return 2
    return 0


@njit(cache=True)
def update(cells, costs, goal, rows, cols, g, rhs, cost, hkey, hid, pos, hsize):
    """Set ``cost[cells[k]] = costs[k]``; the neighbours of each real change get UpdateVertex,
    once all costs are set (their final ``rhs`` is the same as updating after each change)."""
    last = rows * cols - cols
    todo = np.empty(4 * cells.size + 1, np.int64)
    nt: int | np.int64 = np.int64(0)
    for k in range(cells.size):
        d = cells[k]
        if cost[d] != costs[k]:
            cost[d] = costs[k]
            nt = _around(d, cols, last, todo, nt)
    hsize[0] = _revise(todo, nt, goal, cols, last, g, rhs, cost, hkey, hid, pos, hsize[0])


@njit(cache=True)
def repair(start, margin, goal, rows, cols, g, rhs, cost, hkey, hid, pos, hsize):
    """LPA*'s ComputeShortestPath until ``start`` is consistent and the least key exceeds
    ``g(start)·(1 + margin) + margin``. Returns the number of cells expanded.

    The hot loop, so UpdateVertex (:func:`_revise`) and the queue's operations are written out
    here around :func:`_place`: each level of calls, with its arrays, costs about as much as the
    work (measured: this loop is twice as fast as the same one through the helpers)."""
    expanded = 0
    hn = hsize[0]
    last = rows * cols - cols
    todo = np.empty(5, np.int64)
    while hn > 0:
        gs = g[start]
        if gs == rhs[start] and hkey[0] > gs * (1.0 + margin) + margin:
            break
        i = hid[0]
        pos[i] = -1
        hn -= 1
        if hn > 0:
            _place(hkey, hid, pos, hn, np.int64(0), hkey[hn], hid[hn])
        expanded += 1
        nt: int | np.int64 = np.int64(0)
        if g[i] > rhs[i]:
            g[i] = rhs[i]  # consistent now: only its neighbours need UpdateVertex
        else:
            g[i] = _INF  # itself and its neighbours
            todo[0] = i
            nt = 1
        nt = _around(i, cols, last, todo, nt)
        for t in range(nt):
            n = todo[t]
            if n == goal:
                continue
            best = _INF
            c = n % cols
            if n >= cols:
                v = g[n - cols] + cost[n - cols]
                if v < best:
                    best = v
            if n < last:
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
            j = pos[n]
            if gn != best:
                key = gn if gn < best else best
                if j < 0:
                    hn += 1
                    _place(hkey, hid, pos, hn, hn - 1, key, n)
                elif key != hkey[j]:
                    _place(hkey, hid, pos, hn, j, key, n)
            elif j >= 0:
                pos[n] = -1
                hn -= 1
                if j < hn:
                    _place(hkey, hid, pos, hn, j, hkey[hn], hid[hn])
    hsize[0] = hn
    return expanded


@njit(cache=True)
def dijkstra(cost, goal, rows, cols):
    """Every cell's cost-to-go: ``d(goal) = 0`` and ``d(n) = min over neighbours m of
    d(m) + cost[m]`` (``inf`` where the goal cannot be reached), by Dijkstra from the goal.

    The heap is written out here rather than through :func:`_queue` / :func:`_dequeue`: the
    calls, with their arrays, cost a third of the time on the full search."""
    size = rows * cols
    dist = np.full(size, _INF)
    hkey = np.empty(size)
    hid = np.empty(size, np.int64)
    pos = np.full(size, -1, np.int64)
    dist[goal] = 0.0
    hkey[0], hid[0], pos[goal], hn = 0.0, goal, 0, 1
    last = size - cols
    while hn > 0:
        n = hid[0]  # settled: its distance is final
        hn -= 1
        if hn > 0:  # the last entry into the root's hole, sifted down
            k, i, j = hkey[hn], hid[hn], 0
            while True:
                c = 2 * j + 1
                if c >= hn:
                    break
                if c + 1 < hn and (
                    hkey[c + 1] < hkey[c] or (hkey[c + 1] == hkey[c] and hid[c + 1] < hid[c])
                ):
                    c += 1
                if not (hkey[c] < k or (hkey[c] == k and hid[c] < i)):
                    break
                hkey[j], hid[j] = hkey[c], hid[c]
                pos[hid[j]] = j
                j = c
            hkey[j], hid[j], pos[i] = k, i, j
        v = dist[n] + cost[n]  # entering n from any of its neighbours
        cn = n % cols
        for t in range(4):  # MOVES order
            if t == 0:
                if n < cols:
                    continue
                m = n - cols
            elif t == 1:
                if n >= last:
                    continue
                m = n + cols
            elif t == 2:
                if cn == 0:
                    continue
                m = n - 1
            else:
                if cn == cols - 1:
                    continue
                m = n + 1
            if v < dist[m]:  # a settled m has dist[m] <= dist[n] <= v
                dist[m] = v
                j = pos[m]
                if j < 0:
                    j, hn = hn, hn + 1
                while j > 0:  # a lower key only moves up
                    p = (j - 1) >> 1
                    if not (v < hkey[p] or (v == hkey[p] and m < hid[p])):
                        break
                    hkey[j], hid[j] = hkey[p], hid[p]
                    pos[hid[j]] = j
                    j = p
                hkey[j], hid[j], pos[m] = v, m, j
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
            for j in range(k):  # not grown[:k] = path: its shape check compiles numba's
                grown[j] = path[j]  # string formatting (seconds on a first run)
            path = grown
        path[k] = i
        k += 1
        total += cost[i]
    return path[:k], total
