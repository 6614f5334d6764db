"""The decoder's integer bookkeeping: components, entry orders, cell classes.

Each function is the exact equivalent of the numpy formulation it replaced (``np.unique`` with
``return_inverse``, ``np.lexsort``, ``scipy.sparse.csgraph.connected_components``, the padded
``np.unique(lines, axis=0)`` of the class merging): flag arrays and stable counting passes over
the keys' range (the rows' cells are a compact range), a check that skips a sort when the
entries are in order already (the rows' usual case), and union-find and partition refinement
compiled with numba. Where a key's range is too wide for a counting pass, the numpy function
itself is used. They only move integers: no floating-point value of the decoder passes through
them, so they cannot change a byte of an estimate (``tests/test_grouping.py`` checks each
against the numpy original).
"""

from __future__ import annotations

import functools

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


def _span_ok(key: IndexArray) -> tuple[int, int] | None:
    """``(min, max − min + 1)`` of ``key`` when a counting pass over that range is cheap."""
    lo, hi = int(key.min()), int(key.max())
    span = hi - lo + 1
    return (lo, span) if span <= 8 * key.size + 4096 else None


def dense(cell: IndexArray) -> tuple[IndexArray, IndexArray]:
    """``np.unique(cell, return_inverse=True)``: the sorted distinct cells and each entry's
    index among them (flags over the cells' range, or ``np.unique`` where that range is wide)."""
    if not cell.size:
        return cell.copy(), np.zeros(0, dtype=np.int64)
    got = _span_ok(cell)
    if got is None:
        uniq, inverse = np.unique(cell, return_inverse=True)
        return uniq, inverse.ravel()
    return _dense_flags(cell, got[0], got[1])


@njit(cache=True)
def _dense_flags(cell: IndexArray, lo: int, span: int) -> tuple[IndexArray, IndexArray]:
    slot = np.zeros(span, dtype=np.int64)
    for k in range(cell.size):
        slot[cell[k] - lo] = 1
    uniq = np.empty(cell.size, dtype=np.int64)
    m = 0
    for j in range(span):
        if slot[j]:
            uniq[m] = lo + j
            slot[j] = m
            m += 1
    inverse = np.empty(cell.size, dtype=np.int64)
    for k in range(cell.size):
        inverse[k] = slot[cell[k] - lo]
    return uniq[:m].copy(), inverse


@njit(cache=True)
def _counting(key: IndexArray, lo: int, span: int, order: IndexArray) -> IndexArray:
    """``order`` stably re-sorted by ``key`` (a counting sort over ``[lo, lo + span)``)."""
    count = np.zeros(span + 1, dtype=np.int64)
    for k in range(order.size):
        count[key[order[k]] - lo + 1] += 1
    for j in range(span):
        count[j + 1] += count[j]
    out = np.empty(order.size, dtype=np.int64)
    for k in range(order.size):
        e = order[k]
        at = key[e] - lo
        out[count[at]] = e
        count[at] += 1
    return out


def lex_order(*keys: IndexArray) -> IndexArray:
    """``np.lexsort(keys)`` (the last key primary, ties in position order): one stable counting
    pass per key, or ``np.lexsort`` itself where a key's range is wide."""
    n = keys[0].size
    if not n:
        return np.zeros(0, dtype=np.int64)
    spans = [_span_ok(k) for k in keys]
    if any(sp is None for sp in spans):
        return np.lexsort(keys)
    order = np.arange(n)
    for k, sp in zip(keys, spans, strict=True):
        assert sp is not None
        order = _counting(k, sp[0], sp[1], order)
    return order


@njit(cache=True)
def _presorted(major: IndexArray, minor: IndexArray) -> bool:
    """The pairs ``(major, minor)`` strictly increase (already in lexicographic order)."""
    for k in range(1, major.size):
        if major[k] < major[k - 1] or (major[k] == major[k - 1] and minor[k] <= minor[k - 1]):
            return False
    return True


def pair_order(major: IndexArray, minor: IndexArray) -> IndexArray:
    """``np.lexsort((minor, major))`` (the identity when the pairs are in order already)."""
    if _presorted(major, minor):
        return np.arange(major.size)
    return np.lexsort((minor, major))


def by_label(rid: IndexArray, cell: IndexArray, lab: IndexArray, n_rows: int) -> IndexArray:
    """``np.lexsort((cell, rid, lab))`` (``n_rows`` is kept for the callers): when the entries
    are in (row, cell) order already, as the rows' entries usually are, a single stable counting
    pass by label."""
    if rid.size and _presorted(rid, cell):
        got = _span_ok(lab)
        if got is not None:
            return _counting(lab, got[0], got[1], np.arange(rid.size))
    return lex_order(cell, rid, lab)


def row_labels(rid: IndexArray, cell: IndexArray, n_rows: int) -> IndexArray:
    """The component label of every row: rows sharing a cell are joined, transitively.

    Labels are 0, 1, ... in the order of each component's smallest cell, rows without a cell
    last in row order (the order ``connected_components`` gives on the graph cells-then-rows);
    when no cell lies in two rows, simply the row index.
    """
    cells, inverse = dense(cell)
    if cells.size == cell.size:
        return np.arange(n_rows)
    return _union_rows(rid, inverse, cells.size, n_rows)


@njit(cache=True)
def union_roots(n: int, a: IndexArray, b: IndexArray) -> IndexArray:
    """The component root (its smallest node) of each of ``n`` nodes joined by ``a[i] — b[i]``."""
    parent = np.arange(n)
    for k in range(a.size):
        ri, rj = _find(parent, a[k]), _find(parent, b[k])
        if ri != rj:
            parent[max(ri, rj)] = min(ri, rj)
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        out[i] = _find(parent, i)
    return out


@njit(cache=True)
def _union_rows(rid: IndexArray, inverse: IndexArray, m: int, n_rows: int) -> IndexArray:
    parent = np.arange(m + n_rows)
    for k in range(rid.size):  # union by the smaller root: a root is its component's minimum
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


def component_index(
    rid: IndexArray, cell: IndexArray
) -> tuple[IndexArray, IndexArray, IndexArray, IndexArray]:
    """``np.unique`` with ``return_inverse`` of the cells and of ``rid`` (non-decreasing, not
    empty): ``(var_ids, col, row_ids, row)``."""
    var_ids, col = dense(cell)
    new = np.empty(rid.size, dtype=bool)
    new[0] = True
    np.not_equal(rid[1:], rid[:-1], out=new[1:])
    return var_ids, col, rid[new], np.cumsum(new) - 1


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
    count = np.zeros(n_rows + 1, dtype=np.int64)  # entries by row: a counting sort
    for k in range(row.size):
        count[row[k] + 1] += 1
    for r in range(n_rows):
        count[r + 1] += count[r]
    order = np.empty(row.size, dtype=np.int64)
    for k in range(row.size):
        order[count[row[k]]] = k
        count[row[k]] += 1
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


@functools.cache
def load() -> None:
    """Every kernel loaded now (compiled once per machine, then from numba's cache; ≈ 2 s on a
    loaded machine): :class:`protocol.decoder.Decoder` calls this when it is made, so a robot
    pays it as it sets up its run, not in the middle of a tick, where its peers time out, and a
    process that never decodes never pays it."""
    rid = np.array([0, 0, 1, 1], dtype=np.int64)
    cell = np.array([3, 5, 5, 7], dtype=np.int64)
    row_labels(rid, cell, 2)
    by_label(rid, cell, rid, 2)
    lex_order(cell[::-1].copy(), rid)
    union_roots(4, rid, rid + 2)
    component_index(rid, cell)
    cell_classes(rid, np.array([0, 1, 1, 2], dtype=np.int64), 2, 3)
