"""The compiled bookkeeping of protocol.grouping against the numpy formulations it replaced."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from protocol import grouping


def _rows(rng: np.random.Generator, n_rows: int, n_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """Random rows (distinct cells within a row), entries in row order, cells unsorted."""
    rid, cell = [], []
    for r in range(n_rows):
        k = int(rng.integers(0, 6))
        cs = rng.choice(n_cells, size=min(k, n_cells), replace=False)
        if r % 2:  # the rows' usual case: cells in order (the compiled fast paths)
            cs = np.sort(cs)
        rid += [r] * cs.size
        cell += cs.tolist()
    return np.array(rid, dtype=np.int64), np.array(cell, dtype=np.int64)


def _labels_numpy(rid: np.ndarray, cell: np.ndarray, n_rows: int) -> np.ndarray:
    cells, inverse = np.unique(cell, return_inverse=True)
    if cells.size == cell.size:
        return np.arange(n_rows)
    m = cells.size
    g = sp.coo_matrix((np.ones(cell.size), (inverse, m + rid)), shape=(m + n_rows, m + n_rows))
    label = connected_components(g.tocsr(), directed=False)[1][m:]
    return np.unique(label, return_inverse=True)[1].ravel()


@pytest.mark.parametrize("seed", range(40))
def test_kernels_match_numpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_rows, n_cells = int(rng.integers(1, 30)), int(rng.integers(1, 40))
    rid, cell = _rows(rng, n_rows, n_cells)
    if seed % 3 == 0:  # every row's cells in order: the presorted paths
        cell = cell[np.lexsort((cell, rid))]
    if seed % 5 == 0:  # cells far apart: the wide-range fallbacks
        cell = cell * 100_003
    lab = grouping.row_labels(rid, cell, n_rows)
    assert np.array_equal(lab, _labels_numpy(rid, cell, n_rows))
    e_lab = lab[rid]
    got = grouping.by_label(rid, cell, e_lab, n_rows)
    assert np.array_equal(got, np.lexsort((cell, rid, e_lab)))
    var_ids, col, row_ids, row = grouping.component_index(rid, cell)
    want_v, want_c = np.unique(cell, return_inverse=True)
    want_r, want_row = np.unique(rid, return_inverse=True)
    for a, b in ((var_ids, want_v), (col, want_c), (row_ids, want_r), (row, want_row)):
        assert np.array_equal(a, b.ravel())
    # classes: identical sorted row lists, numbered by first variable
    n_vars = var_ids.size
    cls, rep = grouping.cell_classes(row, col, row_ids.size, n_vars)
    lines = [tuple(sorted(row[col == v].tolist())) for v in range(n_vars)]
    first: dict[tuple[int, ...], int] = {}
    want = [first.setdefault(line, len(first)) for line in lines]
    assert cls.tolist() == want
    assert rep.tolist() == [want.index(c) for c in range(len(first))]
    assert np.array_equal(grouping.pair_order(e_lab, cell), np.lexsort((cell, e_lab)))
    assert np.array_equal(grouping.pair_order(rid, cell), np.lexsort((cell, rid)))
    m = want_v.size
    roots = grouping.union_roots(n_rows + m, rid, n_rows + col)
    g = sp.coo_matrix((np.ones(rid.size), (rid, n_rows + col)), shape=(roots.size, roots.size))
    comp = connected_components(g.tocsr(), directed=False)[1]
    smallest = {int(c): int(np.flatnonzero(comp == c)[0]) for c in np.unique(comp)}
    assert roots.tolist() == [smallest[int(c)] for c in comp]
    keys = (cell, rid, rng.integers(0, 7, rid.size))
    assert np.array_equal(grouping.lex_order(*keys), np.lexsort(keys))
