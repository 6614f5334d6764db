"""The normative decoder (paper eq. ``decod_paper``, DESIGN.md §4 and §7).

The estimate is the point of the constraint polytope closest to ½·1::

    x̂ = argmin ||x − ½·1||²   s.t.  0 ≤ x ≤ 1,  x_j = v_j for measured cells,
                                    |mean(x_B) − o_B| ≤ half_step for every row (block B, level o_B)

Rows only couple the unknown cells they contain, so the problem splits into independent
components (connected through shared unknown cells). Each is solved on its own:

- a cell in no row keeps ½ (the prior mean);
- a component with one row has a closed form: every unknown cell of the row takes ``s/u`` with
  ``s`` the point of ``[lo, hi] ∩ [0, u]`` closest to ``u/2`` (by symmetry all cells are equal);
- a component with several rows is one QP, after merging the cells that lie in exactly the same
  rows (they are equal at the optimum), solved exactly by :mod:`protocol.qp` (DAQP warm-started
  from the rows' last working set, canonically polished, Clarabel as the fallback) and cached
  by content so an unchanged component is never solved twice.

``decode_reference`` keeps the naive formulation (one QP over every unknown cell) as the reference
that tests and benchmarks compare against. Both sides of the link run this module, which is what
lets the Supporter's encoder predict the Seeker's reconstruction exactly.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from . import grouping, qp
from .errors import SolverError
from .knowledge import FloatArray, IndexArray, Knowledge, Rows
from .qp import StateArray, WarmStarts, solve_box_qp, solve_component
from .quantize import half_step, levels

PRIOR = 0.5
DEFAULT_CACHE_SIZE = 4096
WarmState = tuple[StateArray, StateArray]  # a snapshot of the QPs' warm-start memory


@dataclass(frozen=True, slots=True)
class Estimate:
    """A decoded map: ``x`` (flat, in [0, 1]; NaN where a fixed cell's value is unknown)."""

    x: FloatArray
    qp_solved: int
    qp_cached: int
    closed_form: int
    seconds: float


@dataclass(frozen=True, slots=True)
class _Reduced:
    """Rows restricted to unknown cells: ``lo ≤ Σ_{j ∈ row} x_j ≤ hi``."""

    rid: IndexArray  # row of each (row, unknown cell) entry
    cell: IndexArray  # unknown cell of each entry
    lo: FloatArray  # per row
    hi: FloatArray
    u: IndexArray  # unknown cells per row


def _reduce(k: Knowledge, rows: Rows) -> _Reduced:
    n_rows = len(rows)
    sizes = np.diff(rows.ptr)
    rid = np.repeat(np.arange(n_rows, dtype=np.int64), sizes)
    cells = rows.cells
    fixed = k.fixed[cells]
    fixed_sum = np.bincount(rid, weights=np.where(fixed, k.values[cells], 0.0), minlength=n_rows)
    if np.isnan(fixed_sum).any():
        bad = int(rid[np.isnan(np.where(fixed, k.values[cells], 0.0))][0])
        raise SolverError(f"row {bad} contains a measured cell whose value is unknown")
    o = rows.levels / levels(k.n_m)
    tol = half_step(k.n_m)
    lo = sizes * (o - tol) - fixed_sum
    hi = sizes * (o + tol) - fixed_sum
    free = ~fixed
    u = np.bincount(rid[free], minlength=n_rows).astype(np.int64)
    return _Reduced(rid=rid[free], cell=cells[free], lo=lo, hi=hi, u=u)


def _concat(a: Rows, b: Rows) -> Rows:
    if not len(b):
        return a
    return Rows(
        ptr=np.concatenate((a.ptr, b.ptr[1:] + a.ptr[-1])),
        cells=np.concatenate((a.cells, b.cells)),
        levels=np.concatenate((a.levels, b.levels)),
    )


class Decoder:
    """Decodes a :class:`Knowledge` (optionally with extra candidate rows), caching components."""

    def __init__(self, cache_size: int = DEFAULT_CACHE_SIZE) -> None:
        self._cache: OrderedDict[bytes, FloatArray] = OrderedDict()
        self._cache_size = cache_size
        self._warm = WarmStarts()  # the QPs' last working sets: speed only, never the result
        grouping.load()  # the compiled bookkeeping, loaded now rather than inside a tick
        qp.load()  # and the dual solver's kernels

    def decode(self, k: Knowledge, extra: Rows | None = None) -> Estimate:
        """The estimate of eq. ``decod_paper`` for ``k`` plus the rows ``extra``."""
        return self.complete(self.prepare(k, extra))

    def prepare(self, k: Knowledge, extra: Rows | None = None) -> Partial:
        """Everything of :meth:`decode` but the QPs of components not in the cache.

        The result holds the exact value of every cell outside :meth:`Partial.pending_cells`, so a
        caller can bound a cost before paying for the QPs (the encoder's exact pruning).
        """
        t0 = time.perf_counter()
        rows = k.rows if extra is None else _concat(k.rows, extra)
        x = np.full(k.size, PRIOR)
        fixed = k.fixed_cells
        x[fixed] = k.values[fixed]
        if not len(rows):
            return Partial(x, [], 0, 0, t0)
        red = _reduce(k, rows)
        row_label = _row_labels(red, len(rows), k.size)
        active = red.u > 0
        per_label = np.bincount(row_label[active], minlength=len(rows))
        single = active & (per_label[row_label] == 1)
        # closed form for one-row components
        u = np.maximum(red.u, 1)
        s = np.clip(red.u / 2.0, np.maximum(red.lo, 0.0), np.minimum(red.hi, red.u))
        entry_single = single[red.rid]
        x[red.cell[entry_single]] = (s / u)[red.rid[entry_single]]
        # one QP per multi-row component, entries grouped by label in a deterministic order
        multi = ~entry_single
        pending: list[_Component] = []
        cached = 0
        if multi.any():
            e_rid, e_cell = red.rid[multi], red.cell[multi]
            e_lab = row_label[e_rid]
            order = grouping.by_label(e_rid, e_cell, e_lab, len(rows))  # by (label, row, cell)
            e_rid, e_cell, e_lab = e_rid[order], e_cell[order], e_lab[order]
            cuts = np.flatnonzero(np.diff(e_lab)) + 1
            for r_part, c_part in zip(np.split(e_rid, cuts), np.split(e_cell, cuts), strict=True):
                cached += self._place(_Component.of(r_part, c_part, red.lo, red.hi), x, pending)
        return Partial(x, pending, cached, int(single.sum()), t0)

    def complete(self, part: Partial) -> Estimate:
        """Solve the pending components of ``part`` (caching them) and return the estimate."""
        for comp in part.pending:
            part.x[comp.var_ids] = self.solve(comp)
        return Estimate(
            part.x, len(part.pending), part.cached, part.closed_form, time.perf_counter() - part.t0
        )

    def solve(self, comp: _Component) -> FloatArray:
        """The QP of one component of a :attr:`Partial.pending`, from the cache or solved into it.

        :meth:`complete` solves each pending component with it; speculative work (the
        Supporter's, while the Seeker's path is on its way) calls it one component at a time.
        """
        got = self._cache.get(comp.key)
        if got is not None:
            self._cache.move_to_end(comp.key)
            return got
        values = solve_component(
            comp.row,
            comp.col,
            comp.lo.size,
            comp.var_ids.size,
            comp.lo,
            comp.hi,
            self._warm,
            comp.row_ids,
            comp.var_ids,
        )
        self._cache[comp.key] = values
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return values

    def checkpoint(self) -> WarmState:
        """The QPs' warm-start memory, to :meth:`rollback` to (speed only, never a result).

        The encoder solves each candidate from the memory the tick started with (the states
        its base had in the last solve, i.e. the optimum the Seeker holds), not from the last
        candidate's, whose rows the next candidate does not have, and keeps the winner's."""
        return self._warm.snapshot()

    def rollback(self, state: WarmState) -> None:
        self._warm.restore(state)

    def base(self, k: Knowledge) -> Base:
        """``k`` decomposed once, to :meth:`Base.with_rows` many candidate row sets cheaply."""
        return Base(self, k)

    def _place(self, comp: _Component, x: FloatArray, pending: list[_Component]) -> int:
        """Fill ``x`` from the cache (returns 1) or queue ``comp`` as pending (returns 0)."""
        got = self._cache.get(comp.key)
        if got is None:
            pending.append(comp)
            return 0
        self._cache.move_to_end(comp.key)
        x[comp.var_ids] = got
        return 1


@dataclass(frozen=True, slots=True)
class _Component:
    """One multi-row component: its variables, rows and bounds, and its cache key."""

    var_ids: IndexArray  # the unknown cells, sorted
    row_ids: IndexArray  # the rows (their index in the knowledge, then the extra rows'), sorted
    row: IndexArray  # local row of each entry
    col: IndexArray  # local variable of each entry
    lo: FloatArray
    hi: FloatArray
    key: bytes

    @staticmethod
    def of(rid: IndexArray, cell: IndexArray, lo_all: FloatArray, hi_all: FloatArray) -> _Component:
        var_ids, col, row_ids, row = grouping.component_index(rid, cell)  # rid non-decreasing
        lo, hi = lo_all[row_ids], hi_all[row_ids]
        key = b"".join(
            (var_ids.tobytes(), rid.tobytes(), cell.tobytes(), lo.tobytes(), hi.tobytes())
        )
        return _Component(var_ids, row_ids, row, col, lo, hi, key)


@dataclass(slots=True)
class Partial:
    """A decode whose uncached multi-row components are not solved yet (:meth:`Decoder.prepare`).

    ``x`` is exact on every cell but :meth:`pending_cells`; :meth:`Decoder.complete` fills those.
    """

    x: FloatArray
    pending: list[_Component]
    cached: int
    closed_form: int
    t0: float

    def pending_cells(self) -> IndexArray:
        if not self.pending:
            return np.zeros(0, dtype=np.int64)
        return np.concatenate([c.var_ids for c in self.pending])


class Base:
    """A knowledge's rows split into components once, for many candidate row sets.

    The encoder tries every template on the same mirror; each template's rows touch only the
    components that share an unknown cell with them. :meth:`with_rows` merges just those with
    the new rows and reuses the rest, and gives the same :class:`Partial` as
    ``Decoder.prepare(k, extra)`` (same components, same cache keys, same values).
    """

    def __init__(self, decoder: Decoder, k: Knowledge) -> None:
        self.decoder, self.k = decoder, k
        self.n_rows = len(k.rows)
        x = np.full(k.size, PRIOR)
        fixed = k.fixed_cells
        x[fixed] = k.values[fixed]
        # the component of each unknown cell in a row: ``label_cells`` sorted, ``labels`` beside
        self.label_cells, self.labels = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        empty_i, empty_f = np.zeros(0, dtype=np.int64), np.zeros(0)
        self.lo, self.hi = empty_f, empty_f
        self.rid, self.cell, self.start = empty_i, empty_i, np.zeros(1, dtype=np.int64)
        self.multi: dict[int, _Component] = {}  # components with several rows, by label
        self.closed_form = 0
        self.single = np.zeros(0, dtype=bool)
        if self.n_rows:
            red = _reduce(k, k.rows)
            self.lo, self.hi = red.lo, red.hi
            label = _row_labels(red, self.n_rows, k.size)
            active = red.u > 0
            per_label = np.bincount(label[active], minlength=self.n_rows)
            self.single = active & (per_label[label] == 1)
            self.closed_form = int(self.single.sum())
            u = np.maximum(red.u, 1)
            s = np.clip(red.u / 2.0, np.maximum(red.lo, 0.0), np.minimum(red.hi, red.u))
            one = self.single[red.rid]
            x[red.cell[one]] = (s / u)[red.rid[one]]
            e_lab = label[red.rid]
            self.label_cells, at = grouping.dense(red.cell)
            self.labels = np.empty(self.label_cells.size, dtype=np.int64)
            self.labels[at] = e_lab  # every entry of a cell has the cell's one label
            order = grouping.by_label(red.rid, red.cell, e_lab, self.n_rows)
            self.rid, self.cell, e_lab = red.rid[order], red.cell[order], e_lab[order]
            # entries of label L are rid/cell[start[L]:start[L+1]], sorted by (row, cell)
            self.start = np.searchsorted(e_lab, np.arange(self.n_rows + 1))
            multi = np.bincount(e_lab[~self.single[self.rid]], minlength=self.n_rows)
            for lab in np.flatnonzero(multi).tolist():
                a, b = self.start[lab], self.start[lab + 1]
                self.multi[lab] = _Component.of(self.rid[a:b], self.cell[a:b], red.lo, red.hi)
        self.x = x

    def label_of(self, cells: IndexArray) -> IndexArray:
        """The component label of each of ``cells`` (−1 for a cell in no row of the base)."""
        out = np.full(cells.size, -1, dtype=np.int64)
        if not self.label_cells.size:
            return out
        at = np.minimum(np.searchsorted(self.label_cells, cells), self.label_cells.size - 1)
        hit = self.label_cells[at] == cells
        out[hit] = self.labels[at[hit]]
        return out

    def with_rows(self, extra: Rows) -> Partial:
        """``Decoder.prepare(k, extra)``, reusing the components ``extra`` does not touch."""
        t0 = time.perf_counter()
        x = self.x.copy()
        red = _reduce(self.k, extra)
        n_base = self.n_rows
        if red.cell.size == 0:  # no new row holds an unknown cell: nothing merges
            return self._untouched(x, set(), [], 0, self.closed_form, t0)
        touched_lab = self.label_of(red.cell)
        # group the new rows with the components they touch: nodes are new rows, then the
        # touched components and the new unknown cells that no old row holds
        node = np.where(touched_lab >= 0, touched_lab, n_base + red.cell)
        keys, inv = grouping.dense(node)
        n_new = len(extra)
        group = grouping.union_roots(n_new + keys.size, red.rid, n_new + inv)
        active = red.u > 0
        lo_all, hi_all = np.concatenate((self.lo, red.lo)), np.concatenate((self.hi, red.hi))
        touched_set: set[int] = set()
        pending: list[_Component] = []
        cached, closed_form = 0, self.closed_form
        u = np.maximum(red.u, 1)
        s = np.clip(red.u / 2.0, np.maximum(red.lo, 0.0), np.minimum(red.hi, red.u))
        key_is_label = keys < n_base
        for g in np.unique(group[:n_new][active]).tolist():
            new_rows = np.flatnonzero((group[:n_new] == g) & active)
            labels = keys[key_is_label & (group[n_new:] == g)].tolist()
            if not labels and new_rows.size == 1:  # a new row alone: closed form
                r = int(new_rows[0])
                mine = red.rid == r
                x[red.cell[mine]] = s[r] / u[r]
                closed_form += 1
                continue
            touched_set.update(labels)
            closed_form -= int(sum(self.single[self.rid[self.start[lab]]] for lab in labels))
            flag = np.zeros(n_new, dtype=bool)
            flag[new_rows] = True
            mine = flag[red.rid]
            rid = np.concatenate(
                [self.rid[self.start[lab] : self.start[lab + 1]] for lab in labels]
                + [red.rid[mine] + n_base]
            )
            cell = np.concatenate(
                [self.cell[self.start[lab] : self.start[lab + 1]] for lab in labels]
                + [red.cell[mine]]
            )
            order = grouping.pair_order(rid, cell)  # by (row, cell)
            comp = _Component.of(rid[order], cell[order], lo_all, hi_all)
            cached += self.decoder._place(comp, x, pending)
        return self._untouched(x, touched_set, pending, cached, closed_form, t0)

    def _untouched(
        self,
        x: FloatArray,
        touched: set[int],
        pending: list[_Component],
        cached: int,
        closed_form: int,
        t0: float,
    ) -> Partial:
        """Add the old multi-row components the new rows leave alone (cached or pending)."""
        for lab, comp in self.multi.items():
            if lab not in touched:
                cached += self.decoder._place(comp, x, pending)
        return Partial(x, pending, cached, closed_form, t0)


def _row_labels(red: _Reduced, n_rows: int, n_cells: int) -> IndexArray:
    """The component of every row (rows sharing an unknown cell, transitively).

    Labels are numbered in the order of each component's smallest unknown cell (then the rows
    without an unknown cell, in row order), or are the row index when no unknown cell lies in
    two rows (e.g. FI). Union-find over the rows' entries (:func:`protocol.grouping.row_labels`):
    the work follows the rows, not the map. ``n_cells`` is kept for the callers.
    """
    return grouping.row_labels(red.rid, red.cell, n_rows)


def decode_reference(k: Knowledge, extra: Rows | None = None) -> FloatArray:
    """The naive decoder: one QP over every unknown cell (reference for tests and benchmarks)."""
    rows = k.rows if extra is None else _concat(k.rows, extra)
    x = np.full(k.size, PRIOR)
    x[k.fixed] = k.values[k.fixed]
    unknown = np.flatnonzero(~k.fixed)
    if not len(rows) or not unknown.size:
        return x
    red = _reduce(k, rows)
    keep = red.u > 0
    new_row = np.cumsum(keep) - 1
    col = np.searchsorted(unknown, red.cell)
    a = sp.csc_matrix(
        (np.ones(red.cell.size), (new_row[red.rid], col)), shape=(int(keep.sum()), unknown.size)
    )
    x[unknown] = solve_box_qp(a, red.lo[keep], red.hi[keep])
    return x
