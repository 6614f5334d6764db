"""What the Seeker knows about the map: exact cells and averaging rows (paper eq. ``constraints``).

The Seeker's own measurements are exact (``fixed``). Every abstraction adds one *row* per block
sent: the block's cells and the quantized level of their mean. The Supporter keeps a mirror of
the same object, built from the same messages, so both sides decode the same problem.

``known`` is what both sides use to decide which blocks are worth sending (DESIGN.md §4): a cell
is known when it is fixed or when a row describes it alone (a full-resolution value). Both sides
derive it from the same messages, so it never travels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .quantize import check_value_bits

IndexArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Rows:
    """A batch of averaging rows in CSR form: row ``r`` is ``cells[ptr[r]:ptr[r+1]]``."""

    ptr: IndexArray
    cells: IndexArray
    levels: IndexArray

    @staticmethod
    def from_blocks(blocks: list[IndexArray], levels: npt.ArrayLike) -> Rows:
        lv = np.asarray(levels, dtype=np.int64).reshape(-1)
        if len(blocks) != lv.size:
            raise ValueError(f"{len(blocks)} blocks but {lv.size} levels")
        sizes = np.array([b.size for b in blocks], dtype=np.int64)
        ptr = np.concatenate(([0], np.cumsum(sizes))).astype(np.int64)
        cells = np.concatenate(blocks).astype(np.int64) if blocks else np.zeros(0, np.int64)
        return Rows(ptr=ptr, cells=cells, levels=lv)

    @staticmethod
    def empty() -> Rows:
        z = np.zeros(0, dtype=np.int64)
        return Rows(ptr=np.zeros(1, dtype=np.int64), cells=z, levels=z)

    def __len__(self) -> int:
        return self.levels.size


@dataclass
class Knowledge:
    """Exact cells plus averaging rows over a ``shape`` map, with ``n_m``-bit levels."""

    shape: tuple[int, int]
    n_m: int
    fixed: npt.NDArray[np.bool_] = field(init=False)
    values: FloatArray = field(init=False)
    known: npt.NDArray[np.bool_] = field(init=False)
    _blocks: list[IndexArray] = field(init=False, default_factory=list)
    _levels: list[int] = field(init=False, default_factory=list)
    _rows: Rows | None = field(init=False, default=None)
    _rows_n: int = field(init=False, default=0)  # how many of ``_blocks`` ``_rows`` holds
    # flat indices added since the sorted sets below were last formed (kept incrementally, so
    # a step's work follows the cells it adds, not the map's size)
    _new_fixed: list[IndexArray] = field(init=False, default_factory=list)
    _new_touched: list[IndexArray] = field(init=False, default_factory=list)
    _fixed_cells: IndexArray = field(init=False)
    _touched: IndexArray = field(init=False)

    def __post_init__(self) -> None:
        check_value_bits(self.n_m)
        n = self.shape[0] * self.shape[1]
        self.fixed = np.zeros(n, dtype=bool)
        self.values = np.full(n, np.nan)
        self.known = np.zeros(n, dtype=bool)
        self._fixed_cells = self._touched = np.zeros(0, dtype=np.int64)

    @property
    def size(self) -> int:
        return self.fixed.size

    def measure(self, cells: npt.ArrayLike, values: npt.ArrayLike) -> None:
        """Add exact measurements (flat indices and their true values; NaN = value unknown)."""
        idx = np.asarray(cells, dtype=np.int64).reshape(-1)
        self.fixed[idx] = True
        self.values[idx] = values
        self.known[idx] = True
        self._new_fixed.append(idx)
        self._new_touched.append(idx)

    @property
    def fixed_cells(self) -> IndexArray:
        """The flat indices of the fixed cells, sorted (``np.flatnonzero(fixed)``)."""
        if self._new_fixed:
            self._fixed_cells = _merge(self._fixed_cells, self._new_fixed)
            self._new_fixed = []
        return self._fixed_cells

    @property
    def touched(self) -> IndexArray:
        """The flat indices of every cell fixed or in a row, sorted: the only cells whose decoded
        value can differ from the prior (every other cell keeps ½)."""
        if self._new_touched:
            self._touched = _merge(self._touched, self._new_touched)
            self._new_touched = []
        return self._touched

    def fill_values(self, truth: FloatArray, cells: IndexArray | None = None) -> None:
        """Fill fixed cells whose value was unknown (NaN) from ``truth`` where it is finite.

        The Supporter's mirror learns *which* cells the Seeker measured from its path, and their
        values only once it senses them itself. ``cells``: only these flat cells can have got a
        value since the last call (the newly sensed ones), so only they are looked at.
        """
        if cells is None:
            gap = self.fixed & np.isnan(self.values) & np.isfinite(truth)
            self.values[gap] = truth[gap]
            return
        idx = np.asarray(cells, dtype=np.int64)
        at = idx[self.fixed[idx] & np.isnan(self.values[idx]) & np.isfinite(truth[idx])]
        self.values[at] = truth[at]

    def add_rows(self, blocks: list[IndexArray], levels: npt.ArrayLike) -> None:
        """Add one averaging row per block: the mean of its cells quantized to ``levels``."""
        lv = np.asarray(levels, dtype=np.int64).reshape(-1)
        for b, q in zip(blocks, lv, strict=True):
            self._blocks.append(np.asarray(b, dtype=np.int64))
            self._levels.append(int(q))
            if b.size == 1:
                self.known[b] = True
        if blocks:
            self._new_touched.append(
                np.concatenate([np.asarray(b, dtype=np.int64) for b in blocks])
            )

    def mark_described(self, blocks: list[IndexArray]) -> None:
        """Blocks that a row describes, whose row is not added: a cell alone in one becomes
        known all the same (a team's Supporter mirrors the rows it cannot evaluate this way:
        ``supporter.agent.SupporterAgent.on_peers``)."""
        for b in blocks:
            if b.size == 1:
                self.known[b] = True

    @property
    def rows(self) -> Rows:
        """All rows so far, in the order they were added (extended by the rows added since the
        last call, not rebuilt: the same arrays as ``Rows.from_blocks`` of every block)."""
        if self._rows is None or self._rows_n != len(self._blocks):
            new = Rows.from_blocks(self._blocks[self._rows_n :], self._levels[self._rows_n :])
            old = self._rows
            if old is not None and len(old):
                new = Rows(
                    ptr=np.concatenate((old.ptr, new.ptr[1:] + old.ptr[-1])),
                    cells=np.concatenate((old.cells, new.cells)),
                    levels=np.concatenate((old.levels, new.levels)),
                )
            self._rows, self._rows_n = new, len(self._blocks)
        return self._rows

    def copy(self) -> Knowledge:
        other = Knowledge(self.shape, self.n_m)
        other.fixed = self.fixed.copy()
        other.values = self.values.copy()
        other.known = self.known.copy()
        other._blocks = list(self._blocks)
        other._levels = list(self._levels)
        other._rows, other._rows_n = self._rows, self._rows_n
        other._fixed_cells, other._touched = self.fixed_cells, self.touched
        return other


def _merge(have: IndexArray, new: list[IndexArray]) -> IndexArray:
    """``np.union1d(have, concatenate(new))``: one plain sort of the (mostly sorted)
    concatenation, then the repeats dropped."""
    s = np.sort(np.concatenate([have, *new]).astype(np.int64, copy=False))
    if not s.size:
        return s
    keep = np.empty(s.size, dtype=bool)
    keep[0] = True
    np.not_equal(s[1:], s[:-1], out=keep[1:])
    return s[keep]
