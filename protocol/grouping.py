"""The decoder's integer bookkeeping, compiled: components, entry orders, cell classes.

Each kernel is the exact equivalent of the numpy formulation it replaced (``np.unique``,
``np.lexsort``, ``scipy.sparse.csgraph.connected_components``), written as direct counting and
union-find loops over the rows' entries, so the work follows the rows, never the map. They only
move integers: no floating-point value of the decoder passes through them, so compiling them
cannot change a byte of an estimate.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

IndexArray = npt.NDArray[np.int64]


@njit(cache=True)
def _find(parent: IndexArray, i: int) -> int:
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@njit(cache=True)
def dense(cell: IndexArray) -> tuple[IndexArray, IndexArray]:
    """``np.unique(cell, return_inverse=True)``: the sorted distinct cells and each entry's."""
    order = np.argsort(cell, kind="mergesort")
    inverse = np.empty(cell.size, dtype=np.int64)
    uniq = np.empty(cell.size, dtype=np.int64)
    m = 0
    for k in range(order.size):
        c = cell[order[k]]
        if m == 0 or uniq[m - 1] != c:
            uniq[m] = c
            m += 1
        inverse[order[k]] = m - 1
    return uniq[:m].copy(), inverse


@njit(cache=True)
def row_labels(rid: IndexArray, cell: IndexArray, n_rows: int) -> IndexArray:
    """The component label of every row: rows sharing a cell are joined, transitively.

    Labels are 0, 1, ... in the order of each component's smallest cell, rows without a cell
    last in row order (the order ``connected_components`` gives on the graph cells-then-rows);
    when no cell lies in two rows, simply the row index.
    """
    cells, inverse = dense(cell)
    if cells.size == cell.size:
        return np.arange(n_rows)
    m = cells.size
    parent = np.arange(m + n_rows)
    for k in range(cell.size):  # union by the smaller root: a root is its component's minimum
        ri, rj = _find(parent, inverse[k]), _find(parent, m + rid[k])
        if ri != rj:
            if ri < rj:
                parent[rj] = ri
            else:
                parent[ri] = rj
    flag = np.zeros(m + n_rows, dtype=np.int64)
    root = np.empty(n_rows, dtype=np.int64)
    for r in range(n_rows):
        root[r] = _find(parent, m + r)
        flag[root[r]] = 1
    rank = np.cumsum(flag) - 1
    out = np.empty(n_rows, dtype=np.int64)
    for r in range(n_rows):
        out[r] = rank[root[r]]
    return out


@njit(cache=True)
def by_label(rid: IndexArray, cell: IndexArray, lab: IndexArray, n_labels: int) -> IndexArray:
    """``np.lexsort((cell, rid, lab))`` for ``rid`` non-decreasing: sort each row's run by
    cell (stably), then a stable counting sort by label."""
    n = rid.size
    pre = np.empty(n, dtype=np.int64)
    a = 0
    while a < n:
        b = a + 1
        while b < n and rid[b] == rid[a]:
            b += 1
        pre[a:b] = a + np.argsort(cell[a:b], kind="mergesort")
        a = b
    count = np.zeros(n_labels + 1, dtype=np.int64)
    for k in range(n):
        count[lab[k] + 1] += 1
    for j in range(n_labels):
        count[j + 1] += count[j]
    out = np.empty(n, dtype=np.int64)
    for k in range(n):
        e = pre[k]
        out[count[lab[e]]] = e
        count[lab[e]] += 1
    return out


@njit(cache=True)
def component_index(
    rid: IndexArray, cell: IndexArray
) -> tuple[IndexArray, IndexArray, IndexArray, IndexArray]:
    """``np.unique`` with ``return_inverse`` of the cells and of ``rid`` (non-decreasing):
    ``(var_ids, col, row_ids, row)``."""
    var_ids, col = dense(cell)
    n = rid.size
    row = np.empty(n, dtype=np.int64)
    row_ids = np.empty(n, dtype=np.int64)
    m = 0
    for k in range(n):
        if m == 0 or row_ids[m - 1] != rid[k]:
            row_ids[m] = rid[k]
            m += 1
        row[k] = m - 1
    return var_ids, col, row_ids[:m].copy(), row


@njit(cache=True)
def pair_order(major: IndexArray, minor: IndexArray) -> IndexArray:
    """``np.lexsort((minor, major))``: a stable sort by ``major``, then each run by ``minor``."""
    order = np.argsort(major, kind="mergesort")
    n = order.size
    a = 0
    while a < n:
        b = a + 1
        while b < n and major[order[b]] == major[order[a]]:
            b += 1
        run = order[a:b].copy()
        order[a:b] = run[np.argsort(minor[run], kind="mergesort")]
        a = b
    return order


@njit(cache=True)
def cell_classes(
    row: IndexArray, col: IndexArray, n_rows: int, n_vars: int
) -> tuple[IndexArray, IndexArray]:
    """The class of every variable, and each class's first variable: variables in exactly the
    same rows share one class, numbered in order of their first variable (partition refinement,
    one row at a time)."""
    cls = np.zeros(n_vars, dtype=np.int64)
    cap = n_vars + row.size + 1
    stamp = np.full(cap, -1, dtype=np.int64)  # the row that last split a class ...
    split = np.empty(cap, dtype=np.int64)  # ... and the class its members moved to
    seen = np.full(n_vars, -1, dtype=np.int64)
    order = np.argsort(row, kind="mergesort")
    fresh = 1
    for k in range(order.size):
        r, v = row[order[k]], col[order[k]]
        if seen[v] == r:
            continue
        seen[v] = r
        old = cls[v]
        if stamp[old] != r:
            stamp[old] = r
            split[old] = fresh
            fresh += 1
        cls[v] = split[old]
    rank = np.full(fresh, -1, dtype=np.int64)
    rep = np.empty(n_vars, dtype=np.int64)
    n_cls = 0
    for v in range(n_vars):
        if rank[cls[v]] < 0:
            rank[cls[v]] = n_cls
            rep[n_cls] = v
            n_cls += 1
        cls[v] = rank[cls[v]]
    return cls, rep[:n_cls].copy()
