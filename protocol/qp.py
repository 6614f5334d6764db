"""The decoder's component QPs: class merging, the exact solver, and Clarabel (the reference).

:func:`solve_component` merges a component's cells into classes and calls :func:`solve`: an
exact dual active-set method, warm-started, canonically polished, with DAQP and then
:func:`solve_box_qp` (Clarabel) as the fallbacks; ``protocol.decoder.decode_reference`` also
uses Clarabel for its whole-problem QP.

The problem (one multi-row component after class merging, :func:`protocol.decoder.solve_component`)::

    min  ½ Σ_j w_j (x_j − ½)²   s.t.  lo ≤ A x ≤ hi,  0 ≤ x ≤ 1        (A ≥ 0, w > 0, lo < hi)

KKT in one line: there is a row multiplier ``λ`` with ``x = clip(½ + W⁻¹Aᵀλ, 0, 1)``, ``λ_i ≤ 0``
only where row ``i`` is at ``hi``, ``λ_i ≥ 0`` only where it is at ``lo``, ``λ_i = 0`` elsewhere.
So an *active set* (each row at ``lo`` / free / at ``hi``, each variable at 0 / free / at 1)
determines the optimum by one linear solve, :func:`polish`.

**How the optimum is found.** On the least-distance form ``u = √w (x − ½)``, started from a
*warm start*: the working set that the same rows and cells had in the last solve that
contained them (:class:`WarmStarts`; the encoder's candidates all extend one growing
component, so most of that set still holds). First the project's own dual active-set method
(:mod:`protocol._dual`: the warm set factorized in one block, the rows' sparsity followed,
a dropped constraint a rank-one update of the factor); if it gives up or its answer does not
certify, DAQP (Arnström, Bemporad and Axehill's dual active-set solver for small dense QPs),
warm, then cold; if that fails too, the caller's fallback (Clarabel, the reference). Every
exact answer goes through the same polish, so which solver found the set never changes the
bytes (``tests/test_qp.py`` compares the two solvers' bytes on random problems).

**Why both robots get identical bytes.** A solver's answer is exact on its working set, but its
rounding depends on the order the set was built in, i.e. on the warm start, i.e. on the
solver's history (the Supporter's decoder has tried ten candidates, the Seeker's one; in-process
they share a cache), and on the solver (the dual method's kernels may reassociate sums). So
the returned ``x`` is never a solver's iterate: it is :func:`polish` of the *canonical* active
set read off it (every constraint within :data:`ACTIVE_TOL`), a fixed sequence of numpy/LAPACK
operations on (problem, set) only. Two exact answers differ by rounding (~1e-14), and a
constraint's slack at the optimum is either ~0 or far above 1e-9, so both read off the same set
and compute the same bytes. The result is then *certified*: the solver's multipliers must
satisfy the KKT conditions at its point (to :data:`KKT_TOL`), the polished point must be
feasible, within :data:`ACTIVE_TOL` of it, and read off the same set again. Anything else falls
back to the next solver, and Clarabel's answer (accurate to ~1e-5 only) is returned as it is.
As everywhere in the decoder, identical bytes assume the same numpy/LAPACK build on both sides,
and the same BLAS thread count (one, the default: ``tools/threads.py``), since the polish's
matrix product rounds as its threads split it.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import clarabel
import daqp
import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.linalg import lapack

from . import _dual as _dual_kernels
from .errors import SolverError
from .grouping import cell_classes

FloatArray = npt.NDArray[np.float64]
StateArray = npt.NDArray[np.int8]  # −1 at the lower bound, 0 free, +1 at the upper bound
IntArray = npt.NDArray[np.int64]
IndexArray = IntArray

PRIOR = 0.5
ACTIVE_TOL = 1e-9  # slack below which a constraint counts as active (the canonical set)
KKT_TOL = 1e-9  # primal feasibility, stationarity and multiplier signs, scaled by the data
PRIMAL_TOL = 1e-11  # the solvers' primal feasibility tolerance (DAQP's default, 1e-6, is not exact)
DUAL_TOL = 1e-12  # a multiplier of the wrong sign beyond this leaves the working set (DAQP's)
SING_TOL = 1e-10  # a constraint whose normal keeps less of its squared norm is dependent
RANK_TOL = 1e-10  # relative pivot below which an active row is dependent on the others
ITER_LIMIT = 5000
_trtrs = lapack.get_lapack_funcs("trtrs", dtype=np.float64)  # the routine solve_triangular calls
_potrf = lapack.get_lapack_funcs("potrf", dtype=np.float64)
# DAQP's constraint flags: active at the upper bound / at the lower bound
_ACTIVE, _LOWER = 1, 2


@dataclass(frozen=True, slots=True)
class QPResult:
    """A solve: ``x``; ``method`` is "dual" (the own dual active-set method), "warm", "cold"
    (DAQP), all polished, or "clarabel"; ``iterations`` the exact solvers'; ``rows``/``cols``
    the final working set (the next warm start)."""

    x: FloatArray
    method: str
    iterations: int
    rows: StateArray
    cols: StateArray


def solve(
    a: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    w: FloatArray,
    fallback: Callable[[], FloatArray],
    rows0: StateArray | None = None,
    cols0: StateArray | None = None,
) -> QPResult:
    """The exact optimum, canonically polished (module docstring); ``fallback()`` is Clarabel."""
    m, n = a.shape
    s = np.sqrt(w)
    u_rows = a / s
    mid = PRIOR * a.sum(axis=1)
    upper, lower = _ldp_bounds(s, mid, lo, hi)
    iterations = 0
    warm = rows0 is not None and cols0 is not None and bool(rows0.any() or cols0.any())
    if not warm:
        rows0 = cols0 = None
    tries = [("dual", _dual, rows0, cols0)]
    if warm:
        tries.append(("warm", _daqp, rows0, cols0))
    tries.append(("cold", _daqp, None, None))
    for method, solver, r0, c0 in tries:
        got = solver(u_rows, s, upper, lower, r0, c0)
        if got is None:
            continue
        x1, lam, it = got
        iterations += it
        x = _certified(a, lo, hi, w, x1, -lam[n:])
        if x is not None:
            rows = np.sign(lam[n:]).astype(np.int8)
            cols = np.sign(lam[:n]).astype(np.int8)
            return QPResult(x, method, iterations, rows, cols)
    x = np.clip(fallback(), 0.0, 1.0)
    return QPResult(x, "clarabel", iterations, np.zeros(m, np.int8), np.zeros(n, np.int8))


def _ldp_bounds(
    s: FloatArray, mid: FloatArray, lo: FloatArray, hi: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The bounds of ``min ½|u|²``, ``u = √w (x − ½)``: the n variables' first, then the rows'
    (``s = √w``, ``mid = ½·A·1``)."""
    return np.concatenate((PRIOR * s, hi - mid)), np.concatenate((-PRIOR * s, lo - mid))


def _dual(
    u_rows: FloatArray,
    s: FloatArray,
    upper: FloatArray,
    lower: FloatArray,
    rows0: StateArray | None,
    cols0: StateArray | None,
) -> tuple[FloatArray, FloatArray, int] | None:
    """The own dual active-set method (:mod:`protocol._dual`) on the least-distance form:
    ``(x, λ, iterations)`` or ``None``. The warm start (``rows0``/``cols0``) is factorized in
    one block when its normals are independent, else taken one constraint at a time."""
    m, n = u_rows.shape
    u = np.ascontiguousarray(u_rows)
    state = np.zeros(n + m, dtype=np.int64)
    if rows0 is not None and cols0 is not None:
        state[:n], state[n:] = cols0, rows0
    ptr, idx, val = _dual_kernels.csr_rows(u)
    ws = np.flatnonzero(state)
    factor = np.zeros((0, 0))
    if 0 < ws.size <= n:
        g = _dual_kernels.gram(u, ptr, idx, val, ws)
        low, info = _potrf(g, lower=1, clean=1)
        if info == 0 and low.diagonal().min() > np.sqrt(SING_TOL * g.diagonal().min()):
            factor = np.ascontiguousarray(low)
    if not factor.size:
        ws = ws[:0]
    limit = min(ITER_LIMIT, 4 * (n + m) + 100)
    got = _dual_kernels.least_distance(
        u, ptr, idx, val, upper, lower, state, ws, factor, PRIMAL_TOL, DUAL_TOL, SING_TOL, limit
    )
    x, lam, it, flag = got
    if flag != _dual_kernels.OPTIMAL:
        return None
    return PRIOR + x / s, lam, int(it)


def _daqp(
    u_rows: FloatArray,
    s: FloatArray,
    upper: FloatArray,
    lower: FloatArray,
    rows0: StateArray | None,
    cols0: StateArray | None,
) -> tuple[FloatArray, FloatArray, int] | None:
    """DAQP on ``min ½|u|²``, ``u = √w (x − ½)``: ``(x, λ, iterations)`` or ``None``.

    ``u_rows = A / √w``, ``s = √w``, bounds from :func:`_ldp_bounds`. λ is DAQP's (bounds
    first, then rows; positive at an upper bound)."""
    m, n = u_rows.shape
    sense = np.zeros(n + m, dtype=np.intc)
    if rows0 is not None and cols0 is not None:
        state = np.concatenate((cols0, rows0))
        sense[state > 0] = _ACTIVE
        sense[state < 0] = _ACTIVE | _LOWER
    try:
        u, _, flag, info = daqp.solve(
            None,
            None,
            u_rows,
            upper,
            lower,
            sense,
            primal_tol=PRIMAL_TOL,
            iter_limit=ITER_LIMIT,
        )
    except Exception:  # a bad warm start or numerical trouble: the next try will do
        return None
    if flag != 1:
        return None
    return PRIOR + np.asarray(u) / s, np.asarray(info["lam"]), int(info["iterations"])


def _certified(
    a: FloatArray, lo: FloatArray, hi: FloatArray, w: FloatArray, x1: FloatArray, lam: FloatArray
) -> FloatArray | None:
    """The canonical polish of an exact answer ``x1`` (row multipliers ``lam``), or ``None``
    unless ``x1`` satisfies the KKT conditions and the polish is consistent with it."""
    ax1 = a @ x1  # each point's row sums, formed once for every test below
    if not kkt_ok(a, lo, hi, w, x1, lam, ax1):
        return None
    rows, cols = canonical(a, lo, hi, x1, ax=ax1)
    x = polish(a, lo, hi, w, rows, cols)
    if np.abs(x - x1).max() > ACTIVE_TOL:
        return None
    ax = a @ x
    if not _feasible(a, lo, hi, x, KKT_TOL, ax):
        return None
    again = canonical(a, lo, hi, x, ax=ax)
    if not (np.array_equal(again[0], rows) and np.array_equal(again[1], cols)):
        return None
    return np.clip(x, 0.0, 1.0)


def canonical(
    a: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    x: FloatArray,
    tol: float = ACTIVE_TOL,
    ax: FloatArray | None = None,
) -> tuple[StateArray, StateArray]:
    """The active set read off a solution ``x``: every constraint within ``tol``
    (``ax``: ``a @ x`` if the caller has it)."""
    if ax is None:
        ax = a @ x
    rows = np.where(ax >= hi - tol, 1, np.where(ax <= lo + tol, -1, 0)).astype(np.int8)
    cols = np.where(x >= 1.0 - tol, 1, np.where(x <= tol, -1, 0)).astype(np.int8)
    return rows, cols


def polish(
    a: FloatArray, lo: FloatArray, hi: FloatArray, w: FloatArray, rows: StateArray, cols: StateArray
) -> FloatArray:
    """The optimum of the equality QP of an active set (a fixed sequence of LAPACK operations).

    Variables in ``cols`` ≠ 0 sit at their bound; rows in ``rows`` ≠ 0 hold with equality at
    ``lo`` / ``hi``; the rest is free: ``x_F = ½ + W⁻¹A_Fᵀλ`` with ``(A_F W⁻¹ A_Fᵀ) λ = r``.
    Nested templates make active rows dependent (a coarse block is the sum of finer ones): a
    pivoted Cholesky keeps an independent subset, which gives the same ``x`` when the set is
    consistent (the caller checks feasibility).
    """
    x = np.where(cols > 0, 1.0, np.where(cols < 0, 0.0, PRIOR))
    free = np.flatnonzero(cols == 0)
    act = np.flatnonzero(rows != 0)
    if not act.size or not free.size:
        return x
    a_act = a[act]
    af = a_act[:, free]
    keep = af.any(axis=1)
    if not keep.all():
        act, a_act, af = act[keep], a_act[keep], af[keep]
        if not act.size:
            return x
    r = np.where(rows[act] > 0, hi[act], lo[act]) - a_act @ x
    winv = 1.0 / w[free]
    gram = (af * winv) @ af.T
    factor, piv, rank, _ = lapack.dpstrf(gram, lower=1, tol=RANK_TOL * gram.diagonal().max())
    p = piv[:rank] - 1
    # L Lᵀ λ = r[p], as two calls of LAPACK's dtrtrs on U = Lᵀ in Fortran order ('U', first
    # transposed, then not): the calls scipy's solve_triangular(tril(L), ·, lower=True) and
    # solve_triangular(tril(L).T, ·) make; dtrtrs reads U's upper triangle only, so the copy
    # needs no zeroing (whatever dpstrf left above L's diagonal lies below U's)
    upper = np.asfortranarray(factor[:rank, :rank].T)
    y, info = _trtrs(upper, r[p], lower=0, trans=1)
    lam, info2 = _trtrs(upper, y, lower=0, trans=0)
    if info or info2:
        raise np.linalg.LinAlgError(f"polish: a singular pivot ({info}, {info2})")
    x[free] = PRIOR + winv * (af[p].T @ lam)
    return x


def kkt_ok(
    a: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    w: FloatArray,
    x: FloatArray,
    lam: FloatArray,
    ax: FloatArray | None = None,
) -> bool:
    """``x`` with the row multipliers ``lam`` satisfies the KKT conditions (to :data:`KKT_TOL`);
    the bounds' multipliers follow from stationarity (``ax``: ``a @ x`` if the caller has it)."""
    if ax is None:
        ax = a @ x
    if not _feasible(a, lo, hi, x, KKT_TOL, ax):
        return False
    scale = _scale(lo, hi)
    lscale = 1.0 + np.abs(lam).max()
    tol = KKT_TOL * lscale
    at_hi, at_lo = ax >= hi - KKT_TOL * scale, ax <= lo + KKT_TOL * scale
    if (lam[~at_hi] < -tol).any() or (lam[~at_lo] > tol).any():
        return False
    z = PRIOR + (a.T @ lam) / w  # the value each variable wants
    at1, at0 = x >= 1.0 - KKT_TOL, x <= KKT_TOL
    free = ~(at1 | at0)
    return not (
        (np.abs(z - x)[free] > tol).any() or (z[at1] < 1.0 - tol).any() or (z[at0] > tol).any()
    )


def _scale(lo: FloatArray, hi: FloatArray) -> float:
    return 1.0 + float(np.abs(hi).max()) + float(np.abs(lo).max())


def _feasible(
    a: FloatArray, lo: FloatArray, hi: FloatArray, x: FloatArray, tol: float, ax: FloatArray
) -> bool:
    slack = tol * _scale(lo, hi)
    return bool(
        (ax >= lo - slack).all()
        and (ax <= hi + slack).all()
        and (x >= -tol).all()
        and (x <= 1.0 + tol).all()
    )


class WarmStarts:
    """The last working-set state of every row (by global row id) and every cell, for the next
    warm start. Only the speed of :func:`solve` depends on this memory, never its result.

    Two arrays indexed by id (0 where nothing is remembered), grown on demand."""

    def __init__(self) -> None:
        self._rows = np.zeros(0, dtype=np.int8)
        self._cells = np.zeros(0, dtype=np.int8)

    def guess(self, row_ids: IntArray, cell_ids: IntArray) -> tuple[StateArray, StateArray]:
        return _recall(self._rows, row_ids), _recall(self._cells, cell_ids)

    def remember(
        self, row_ids: IntArray, cell_ids: IntArray, rows: StateArray, cols: StateArray
    ) -> None:
        self._rows = _store(self._rows, row_ids, rows)
        self._cells = _store(self._cells, cell_ids, cols)

    def snapshot(self) -> tuple[StateArray, StateArray]:
        """The whole memory, to :meth:`restore` later (copies: the memory is updated in place)."""
        return self._rows.copy(), self._cells.copy()

    def restore(self, snap: tuple[StateArray, StateArray]) -> None:
        self._rows, self._cells = snap[0].copy(), snap[1].copy()


def _recall(memory: StateArray, ids: IntArray) -> StateArray:
    out = np.zeros(ids.size, dtype=np.int8)
    known = ids < memory.size
    out[known] = memory[ids[known]]
    return out


def _store(memory: StateArray, ids: IntArray, states: StateArray) -> StateArray:
    if ids.size and int(ids.max()) >= memory.size:
        grown = np.zeros(max(2 * memory.size, int(ids.max()) + 1), dtype=np.int8)
        grown[: memory.size] = memory
        memory = grown
    memory[ids] = states
    return memory


@functools.cache
def load() -> None:
    """The dual solver's kernels loaded now (compiled once per machine, then from numba's
    cache), as ``grouping.load`` does for the bookkeeping: :class:`protocol.decoder.Decoder`
    calls both when it is made, so no robot compiles inside a tick."""
    a = np.array([[1.0, 1.0], [1.0, 0.0]])
    lo, hi = np.array([0.9, 0.2]), np.array([1.0, 0.3])
    rows0, cols0 = np.array([-1, 0], dtype=np.int8), np.zeros(2, dtype=np.int8)
    solve(a, lo, hi, np.ones(2), lambda: np.full(2, PRIOR), rows0, cols0)


def solve_component(
    row: IndexArray,
    col: IndexArray,
    n_rows: int,
    n_vars: int,
    lo: FloatArray,
    hi: FloatArray,
    warm: WarmStarts | None = None,
    row_ids: IndexArray | None = None,
    cell_ids: IndexArray | None = None,
) -> FloatArray:
    """Solve one component, first merging cells that lie in exactly the same rows.

    The objective and the box treat all cells alike and a row only sees the sum of its cells, so
    swapping two cells with the same rows maps the (unique) optimum onto itself: they are equal
    at the optimum. One variable per class, weighted by its size, gives the same solution from a
    much smaller QP (exact, not an approximation). The QP is solved by :func:`protocol.qp.solve`
    (exact, history-independent), warm-started from ``warm`` (the states of the rows
    ``row_ids`` and cells ``cell_ids`` in earlier solves), with Clarabel as its fallback.
    """
    # classes (variables with identical row sets) in order of their first variable, exact
    cls, rep = cell_classes(row, col, n_rows, n_vars)
    size = np.bincount(cls, minlength=rep.size).astype(np.float64)
    a = np.zeros((n_rows, rep.size))
    c_of = cls[col]
    a[row, c_of] = size[c_of]
    rows0 = cols0 = None
    if warm is not None and row_ids is not None and cell_ids is not None:
        rows0, cols0 = warm.guess(row_ids, cell_ids[rep])
    res = solve(a, lo, hi, size, lambda: solve_box_qp(sp.csc_matrix(a), lo, hi, size), rows0, cols0)
    if warm is not None and row_ids is not None and cell_ids is not None:
        warm.remember(row_ids, cell_ids[rep], res.rows, res.cols)
    return res.x[cls]


def solve_box_qp(
    a: sp.csc_matrix, lo: FloatArray, hi: FloatArray, weight: FloatArray | None = None
) -> FloatArray:
    """``argmin Σ w_j (x_j − ½)²`` s.t. ``lo ≤ A x ≤ hi``, ``0 ≤ x ≤ 1`` (Clarabel)."""
    m, n = a.shape
    w = np.ones(n) if weight is None else np.asarray(weight, dtype=np.float64)
    g = _stack_constraints(a if isinstance(a, sp.csc_matrix) else sp.csc_matrix(a))
    h = np.concatenate((hi, -lo, np.ones(n), np.zeros(n)))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = 1e-10
    settings.tol_feas = 1e-10
    settings.max_iter = 200
    try:
        solver = clarabel.DefaultSolver(
            sp.csc_matrix((w, np.arange(n), np.arange(n + 1)), shape=(n, n)),
            -PRIOR * w,
            g,
            h,
            [clarabel.NonnegativeConeT(2 * m + 2 * n)],
            settings,
        )
        sol = solver.solve()
    except BaseException as exn:  # the Rust extension raises its own (Panic) types
        raise SolverError(f"Clarabel failed on a {m}x{n} decoder QP: {exn}") from exn
    status = str(sol.status)
    if status not in ("Solved", "AlmostSolved"):
        raise SolverError(
            f"Clarabel returned {status} on a {m}x{n} decoder QP; the rows are inconsistent "
            "(a level outside what its cells allow); check the quantization width n_m"
        )
    x = np.clip(np.asarray(sol.x, dtype=np.float64), 0.0, 1.0)
    return x


def _stack_constraints(a: sp.csc_matrix) -> sp.csc_matrix:
    """``[A; −A; I; −I]`` in CSC, built column by column without scipy's generic stacking."""
    m, n = a.shape
    a.sort_indices()
    nnz = np.diff(a.indptr)
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(2 * nnz + 2, out=indptr[1:])
    col = np.repeat(np.arange(n), nnz)
    pos = indptr[col] + (np.arange(a.indices.size) - a.indptr[col])
    indices = np.empty(indptr[-1], dtype=np.int32)
    data = np.empty(indptr[-1])
    indices[pos], data[pos] = a.indices, a.data
    indices[pos + nnz[col]], data[pos + nnz[col]] = a.indices + m, -a.data
    indices[indptr[1:] - 2], data[indptr[1:] - 2] = 2 * m + np.arange(n), 1.0
    indices[indptr[1:] - 1], data[indptr[1:] - 1] = 2 * m + n + np.arange(n), -1.0
    return sp.csc_matrix((data, indices, indptr), shape=(2 * m + 2 * n, n))
