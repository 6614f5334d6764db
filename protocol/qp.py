"""An exact active-set solver for the decoder's QP, warm-started, with a canonical final solve.

Status (issue 10): correct and tested (tests/test_qp.py), but NOT used by the decoder yet,
because it is slower than Clarabel. History: a primal-dual active-set (semismooth Newton)
iteration, :func:`active_set`, converged with a verified KKT point on only ~22 % of the 320
multi-row components of a realistic AS episode: the templates are nested (a coarse block is the
union of finer ones), so its working sets were linearly dependent with inconsistent targets.
Goldfarb and Idnani's dual method, :func:`dual_active_set` (what :func:`solve` uses), keeps the
working set independent and solved all 640 of those solves exactly; but from a cold start it
needs ~115 additions/drops per component, each refactorizing ``N W⁻¹ Nᵀ`` from scratch, so it
was ~10× slower than Clarabel there. What it needs to win: factorization updates per
addition/drop (a QR of ``W^-½N`` updated by Givens rotations, as in the original method) and the
bounds eliminated from the working set, and a warm-start memory that keeps the independent
working set (not the canonical set, which may be dependent and then forces a cold start).

The problem (one multi-row component after class merging, :func:`protocol.decoder.solve_component`)::

    min  ½ Σ_j w_j (x_j − ½)²   s.t.  lo ≤ A x ≤ hi,  0 ≤ x ≤ 1        (A ≥ 0, w > 0, lo < hi)

KKT in one line: there is a row multiplier ``λ`` with ``x = clip(½ + W⁻¹Aᵀλ, 0, 1)``, ``λ_i ≤ 0``
only where row ``i`` is at ``hi``, ``λ_i ≥ 0`` only where it is at ``lo``, ``λ_i = 0`` elsewhere.
So an *active set* (each row at ``lo`` / free / at ``hi``, each variable at 0 / free / at 1)
determines the optimum by one linear solve: the free variables are ``½ + W⁻¹A_fᵀλ`` with
``(A_f W⁻¹ A_fᵀ) λ = b − A x_fixed − A_f·½`` over the active rows.

How the active set is found (any way will do; the answer does not depend on it, see below):

1. Goldfarb and Idnani's dual active-set method, started from a *warm start*: the states the
   same rows and cells had in the last solve that contained them, reduced to an independent set
   with nonnegative multipliers. The encoder's candidates all extend one growing component by a
   few rows, so the previous optimum's working set is such a set and only the new rows remain
   to add. At most :data:`MAX_DUAL_ITER` steps;
2. if that does not converge or its KKT check fails: Clarabel (the reference), as before.

**Why both robots get identical bytes.** The returned ``x`` is never the iterate itself. It is
:func:`polish` of the *canonical* active set read off the solution: every row whose slack to
``lo`` / ``hi`` is at most :data:`ACTIVE_TOL`, every variable within :data:`ACTIVE_TOL` of 0 or
1. ``polish`` is a fixed sequence of numpy/LAPACK operations on (problem, active set) only, with
the set in index order. Two solvers that reach the optimum from different histories (the
Supporter's decoder has tried ten candidates, the Seeker's one; in-process they share a cache)
read off the same canonical set, because the solutions differ by rounding (~1e-15) and a
constraint's slack is either ~0 (active) or far above 1e-9; so they compute the same bytes. A
slack within rounding of exactly 1e-9 would be needed to split them. The polished ``x`` is then
checked against the KKT conditions (to :data:`KKT_TOL`); if it fails, the Clarabel answer is
polished and checked the same way, and if that fails too, Clarabel's clipped ``x`` is returned
(the behaviour before this module). As everywhere in the decoder, identical bytes assume the
same numpy/LAPACK build on both sides (the encoder's costs already do).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import nnls

FloatArray = npt.NDArray[np.float64]
StateArray = npt.NDArray[np.int8]  # −1 at the lower bound, 0 free, +1 at the upper bound

PRIOR = 0.5
MAX_ITER = 12
MAX_DUAL_ITER = 2000  # additions and drops of the dual method
ACTIVE_TOL = 1e-9  # slack below which a constraint counts as active (the canonical set)
LOOSE_TOL = 1e-6  # reading Clarabel's interior-point answer (accurate to ~1e-9)
KKT_TOL = 1e-8  # primal feasibility and multiplier signs, scaled by the data
WARM_SIZE = 1 << 15  # remembered row states (and as many cell states)


@dataclass(frozen=True, slots=True)
class QPResult:
    """A solve: ``x``; ``method`` is "active-set", "clarabel" (polished) or "clarabel-raw";
    ``iterations`` the active-set steps; ``rows``/``cols`` the working set (next warm start)."""

    x: FloatArray
    method: str
    iterations: int
    rows: StateArray
    cols: StateArray


def polish(
    a: FloatArray, lo: FloatArray, hi: FloatArray, w: FloatArray, rows: StateArray, cols: StateArray
) -> tuple[FloatArray, FloatArray]:
    """The optimum of the equality QP of an active set: ``(x, λ)`` (closed form, deterministic).

    Variables in ``cols`` ≠ 0 sit at their bound; rows in ``rows`` ≠ 0 hold with equality at
    ``lo`` / ``hi``; the rest is free. Rows without a free variable are dropped (their equality
    is either implied or violated, which the KKT check sees). Dependent rows are solved in the
    least-squares sense, which gives the same (unique) ``x``.
    """
    x = np.where(cols > 0, 1.0, np.where(cols < 0, 0.0, PRIOR))
    lam = np.zeros(a.shape[0])
    free = cols == 0
    act = np.flatnonzero(rows != 0)
    if act.size and free.any():
        af = a[np.ix_(act, np.flatnonzero(free))]
        keep = af.any(axis=1)
        act, af = act[keep], af[keep]
    else:
        act = act[:0]
    if act.size:
        target = np.where(rows[act] > 0, hi[act], lo[act])
        r = target - a[act] @ x  # free variables at ½ in x
        winv = 1.0 / w[free]
        m = (af * winv) @ af.T
        try:
            c = np.linalg.cholesky(m)
            y = np.linalg.solve(c, r)
            sol = np.linalg.solve(c.T, y)
            ok = bool(np.all(np.isfinite(sol))) and np.abs(m @ sol - r).max() <= 1e-10 * (
                1.0 + np.abs(r).max()
            )
        except np.linalg.LinAlgError:
            ok = False
        if not ok:
            sol = np.linalg.lstsq(m, r, rcond=None)[0]
        lam[act] = sol
        x[free] = PRIOR + winv * (af.T @ sol)
    return x, lam


def kkt_ok(
    a: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    w: FloatArray,
    x: FloatArray,
    lam: FloatArray,
    rows: StateArray,
    cols: StateArray,
) -> bool:
    """``x`` (with ``λ`` of the active set ``rows``/``cols``) satisfies the KKT conditions."""
    scale = 1.0 + np.abs(hi).max() + np.abs(lo).max()
    ax = a @ x
    if (ax < lo - KKT_TOL * scale).any() or (ax > hi + KKT_TOL * scale).any():
        return False
    if (x < -KKT_TOL).any() or (x > 1.0 + KKT_TOL).any():
        return False
    lscale = 1.0 + np.abs(lam).max()
    z = PRIOR + (a.T @ lam) / w  # the unconstrained value each variable wants
    if not (
        (lam[rows > 0] > KKT_TOL * lscale).any()
        or (lam[rows < 0] < -KKT_TOL * lscale).any()
        or (z[cols > 0] < 1.0 - KKT_TOL * lscale).any()
        or (z[cols < 0] > KKT_TOL * lscale).any()
    ):
        return True
    # dependent active rows have many multipliers; the least-norm one may have a wrong sign
    # while another is right: look for one with the signs (nonnegative least squares)
    return _signed_multiplier_exists(a, w, x, rows, cols)


def _signed_multiplier_exists(
    a: FloatArray, w: FloatArray, x: FloatArray, rows: StateArray, cols: StateArray
) -> bool:
    """Whether a multiplier with the KKT signs gives stationarity at ``x`` (NNLS, residual 0)."""
    act = np.flatnonzero(rows != 0)
    fixed = np.flatnonzero(cols != 0)
    # unknowns: μ ≥ 0 per active row (λ = −μ at hi, +μ at lo), a slack ≥ 0 per fixed variable
    g = np.zeros((a.shape[1], act.size + fixed.size))
    g[:, : act.size] = (a[act] * -rows[act, None].astype(np.float64)).T
    # free: (Aᵀλ)_j = w_j (x_j − ½); at 0: (Aᵀλ)_j + s = −w_j/2; at 1: (Aᵀλ)_j − s = w_j/2
    target = np.where(cols > 0, w * PRIOR, np.where(cols < 0, -w * PRIOR, w * (x - PRIOR)))
    g[fixed, act.size + np.arange(fixed.size)] = -cols[fixed].astype(np.float64)
    try:
        _, resid = nnls(g, target, maxiter=50 * g.shape[1] + 50)
    except RuntimeError:
        return False
    return bool(resid <= KKT_TOL * (1.0 + np.abs(target).max()) * np.sqrt(target.size))


def canonical(
    a: FloatArray, lo: FloatArray, hi: FloatArray, x: FloatArray, tol: float = ACTIVE_TOL
) -> tuple[StateArray, StateArray]:
    """The active set read off a solution ``x``: constraints within ``tol``."""
    ax = a @ x
    rows = np.where(ax >= hi - tol, 1, np.where(ax <= lo + tol, -1, 0))
    cols = np.where(x >= 1.0 - tol, 1, np.where(x <= tol, -1, 0))
    return rows.astype(np.int8), cols.astype(np.int8)


def active_set(
    a: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    w: FloatArray,
    rows: StateArray,
    cols: StateArray,
) -> tuple[StateArray, StateArray, int] | None:
    """The primal-dual active-set iteration from ``rows``/``cols``; ``None`` if it does not
    converge in :data:`MAX_ITER` solves. Returns the final states and the iteration count."""
    seen: set[bytes] = set()
    for it in range(1, MAX_ITER + 1):
        x, lam = polish(a, lo, hi, w, rows, cols)
        z = PRIOR + (a.T @ lam) / w
        new_cols = np.where(z >= 1.0, 1, np.where(z <= 0.0, -1, 0)).astype(np.int8)
        xc = np.clip(x, 0.0, 1.0)
        ax = a @ xc
        # a row is at hi if its multiplier says so or it is violated (c = 1 in the PDAS rule)
        new_rows = np.where(
            -lam + (ax - hi) > 0.0, 1, np.where(-lam + (ax - lo) < 0.0, -1, 0)
        ).astype(np.int8)
        if np.array_equal(new_rows, rows) and np.array_equal(new_cols, cols):
            return rows, cols, it
        key = new_rows.tobytes() + new_cols.tobytes()
        if key in seen:  # cycling
            return None
        seen.add(key)
        rows, cols = new_rows, new_cols
    return None


def dual_active_set(
    a: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    w: FloatArray,
    rows0: StateArray,
    cols0: StateArray,
) -> tuple[FloatArray, StateArray, StateArray, int] | None:
    """Goldfarb and Idnani's dual active-set method, from the warm start ``rows0``/``cols0``.

    Constraints ``c_k·x ≥ d_k``: rows at ``lo`` (k < m), rows at ``hi`` (m ≤ k < 2m), variables
    at 0, variables at 1. The working set stays linearly independent with nonnegative
    multipliers: each iteration adds the most violated constraint, dropping blocking ones on
    the way (a dependent one is swapped in by a pure dual step). The warm start is first
    reduced to such a set (independent, multipliers ≥ 0); the previous optimum of a component
    that gained a few rows already is one, so only the new rows' violations remain to repair.
    Returns ``(x, rows, cols, iterations)``, or ``None`` after :data:`MAX_DUAL_ITER` steps.
    """
    m, n = a.shape
    c = np.concatenate((a, -a, np.eye(n), -np.eye(n)))
    d = np.concatenate((lo, -hi, np.zeros(n), -np.ones(n)))
    winv = 1.0 / w
    x0 = np.full(n, PRIOR)
    scale = 1.0 + np.abs(d).max()
    eps = 1e-12 * scale
    start = np.concatenate(
        (
            np.flatnonzero(rows0 < 0),
            m + np.flatnonzero(rows0 > 0),
            2 * m + np.flatnonzero(cols0 < 0),
            2 * m + n + np.flatnonzero(cols0 > 0),
        )
    )
    act, u, x = _warm_set(c, d, winv, x0, start)
    steps = 0
    while steps < MAX_DUAL_ITER:
        s = c @ x - d
        p = int(np.argmin(s))
        if s[p] >= -eps:
            break
        up = 0.0
        while steps < MAX_DUAL_ITER:  # add p, dropping blocking constraints on the way
            steps += 1
            cp = c[p]
            if act:
                n_mat = c[act].T
                r = _solve_spd((n_mat.T * winv) @ n_mat, n_mat.T @ (winv * cp))
                if r is None:
                    return None
                z = winv * (cp - n_mat @ r)
            else:
                r, z = np.zeros(0), winv * cp
            pos = r > 1e-14
            t1, k = np.inf, -1
            if pos.any():
                ratios = np.where(pos, u / np.where(pos, r, 1.0), np.inf)
                k = int(np.argmin(ratios))
                t1 = float(ratios[k])
            zc = float(z @ cp)
            dependent = zc <= 1e-14 * float(cp @ (winv * cp))
            if dependent and not np.isfinite(t1):
                return None  # infeasible: cannot happen for the decoder's rows (lo < hi, truth)
            sp_ = float(cp @ x - d[p])
            t2 = np.inf if dependent else -sp_ / zc
            t = min(t1, t2)
            if not dependent:
                x = x + t * z
            u = u - t * r
            up += t
            if t == t2:
                act.append(p)
                u = np.append(u, up)
                break
            del act[k]  # the blocking constraint leaves; try p again
            u = np.delete(u, k)
    else:
        return None
    rows = np.zeros(m, dtype=np.int8)
    cols = np.zeros(n, dtype=np.int8)
    for k in act:
        if k < m:
            rows[k] = -1
        elif k < 2 * m:
            rows[k - m] = 1
        elif k < 2 * m + n:
            cols[k - 2 * m] = -1
        else:
            cols[k - 2 * m - n] = 1
    return x, rows, cols, steps


def _warm_set(
    c: FloatArray, d: FloatArray, winv: FloatArray, x0: FloatArray, start: npt.NDArray[np.int64]
) -> tuple[list[int], FloatArray, FloatArray]:
    """The warm start reduced to an independent set whose multipliers are all ≥ 0, with the
    optimum of the problem restricted to it (the empty set and ½ if nothing of it is usable)."""
    act = start.tolist()
    while act:
        n_mat = c[act].T
        u = _solve_spd((n_mat.T * winv) @ n_mat, d[act] - c[act] @ x0)
        if u is None:  # dependent rows in the guess: start cold
            break
        worst = int(np.argmin(u))
        if u[worst] >= 0.0:
            return act, u, x0 + winv * (n_mat @ u)
        del act[worst]
    return [], np.zeros(0), x0.copy()


def _solve_spd(mat: FloatArray, rhs: FloatArray) -> FloatArray | None:
    """``mat⁻¹ rhs`` for a symmetric positive definite ``mat``; ``None`` if it is singular."""
    try:
        low = np.linalg.cholesky(mat)
    except np.linalg.LinAlgError:
        return None
    if np.diag(low).min() <= 1e-10 * np.sqrt(np.abs(np.diag(mat)).max()):
        return None
    return np.linalg.solve(low.T, np.linalg.solve(low, rhs))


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
    full = a
    a, lo, hi, back = merge_rows(a, lo, hi)
    if rows0 is not None:
        rows0 = _merged_states(rows0, back, a.shape[0])
    res = _solve(a, lo, hi, w, fallback, rows0, cols0)
    return (
        QPResult(res.x, res.method, res.iterations, res.rows[back], res.cols)
        if full is not a
        else res
    )


def merge_rows(
    a: FloatArray, lo: FloatArray, hi: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, npt.NDArray[np.int64]]:
    """Rows with the same coefficients as one row over the intersection of their intervals
    (the same feasible set, fewer dependent rows). ``back`` maps each old row to its new one."""
    uniq, first, back = np.unique(a, axis=0, return_index=True, return_inverse=True)
    back = back.ravel()
    if uniq.shape[0] == a.shape[0]:
        return a, lo, hi, np.arange(a.shape[0])
    order = np.argsort(first, kind="stable")  # keep the rows in order of first appearance
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    back = rank[back]
    new_lo = np.full(order.size, -np.inf)
    new_hi = np.full(order.size, np.inf)
    np.maximum.at(new_lo, back, lo)
    np.minimum.at(new_hi, back, hi)
    return a[np.sort(first)], new_lo, new_hi, back


def _merged_states(rows: StateArray, back: npt.NDArray[np.int64], m: int) -> StateArray:
    out = np.zeros(m, dtype=np.int8)
    out[back] = rows  # any of the merged rows' states is a fine guess
    return out


def _solve(
    a: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    w: FloatArray,
    fallback: Callable[[], FloatArray],
    rows0: StateArray | None,
    cols0: StateArray | None,
) -> QPResult:
    m, n = a.shape
    r0 = np.zeros(m, dtype=np.int8) if rows0 is None else rows0
    c0 = np.zeros(n, dtype=np.int8) if cols0 is None else cols0
    method, exact = "active-set", _exact(a, lo, hi, w, r0, c0)
    xc = None
    if exact is None:  # Clarabel, then its (loosely read) active set made exact
        method, xc = "clarabel", np.clip(fallback(), 0.0, 1.0)
        rows, cols = canonical(a, lo, hi, xc, LOOSE_TOL)
        exact = _checked(a, lo, hi, w, rows, cols) or _exact(a, lo, hi, w, rows, cols)
    if exact is not None:
        x, rows, cols, it = exact
        c_rows, c_cols = canonical(a, lo, hi, x)
        if np.array_equal(c_rows, rows) and np.array_equal(c_cols, cols):
            return QPResult(np.clip(x, 0.0, 1.0), method, it, rows, cols)
        xp, lam = polish(a, lo, hi, w, c_rows, c_cols)
        if kkt_ok(a, lo, hi, w, xp, lam, c_rows, c_cols) or np.abs(xp - x).max() <= ACTIVE_TOL:
            return QPResult(np.clip(xp, 0.0, 1.0), method, it, rows, cols)
    if xc is None:
        xc = np.clip(fallback(), 0.0, 1.0)
    rows, cols = canonical(a, lo, hi, xc)
    return QPResult(xc, "clarabel-raw", 0, rows, cols)


def _checked(
    a: FloatArray, lo: FloatArray, hi: FloatArray, w: FloatArray, rows: StateArray, cols: StateArray
) -> tuple[FloatArray, StateArray, StateArray, int] | None:
    """``polish`` of an active set if it satisfies the KKT conditions, else ``None``."""
    x, lam = polish(a, lo, hi, w, rows, cols)
    return (x, rows, cols, 0) if kkt_ok(a, lo, hi, w, x, lam, rows, cols) else None


def _exact(
    a: FloatArray, lo: FloatArray, hi: FloatArray, w: FloatArray, rows: StateArray, cols: StateArray
) -> tuple[FloatArray, StateArray, StateArray, int] | None:
    """The dual active-set method from ``rows``/``cols``, KKT-checked; ``None`` if it fails."""
    got = dual_active_set(a, lo, hi, w, rows, cols)
    if got is None:
        return None
    _, rows, cols, it = got
    x, lam = polish(a, lo, hi, w, rows, cols)
    return (x, rows, cols, it) if kkt_ok(a, lo, hi, w, x, lam, rows, cols) else None


class WarmStarts:
    """The last state of every row and cell the solver has seen, for the next warm start.

    Rows are keyed by their content (the bytes of their global unknown cells), cells by their
    index. Only the speed of :func:`solve` depends on this memory, never its result.
    """

    def __init__(self, size: int = WARM_SIZE) -> None:
        self._rows: OrderedDict[bytes, int] = OrderedDict()
        self._cells: OrderedDict[int, int] = OrderedDict()
        self._size = size

    def guess(self, row_keys: list[bytes], cell_ids: list[int]) -> tuple[StateArray, StateArray]:
        rows = np.array([self._rows.get(k, 0) for k in row_keys], dtype=np.int8)
        cols = np.array([self._cells.get(c, 0) for c in cell_ids], dtype=np.int8)
        return rows, cols

    def remember(
        self, row_keys: list[bytes], cell_ids: list[int], rows: StateArray, cols: StateArray
    ) -> None:
        for store, keys, states in (
            (self._rows, row_keys, rows.tolist()),
            (self._cells, cell_ids, cols.tolist()),
        ):
            for k, s in zip(keys, states, strict=True):
                store[k] = s  # type: ignore[index]
                store.move_to_end(k)  # type: ignore[arg-type]
            while len(store) > self._size:
                store.popitem(last=False)
