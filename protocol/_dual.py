"""Compiled kernels of the decoder's dual active-set solver (:func:`protocol.qp.solve`).

The problem is the least-distance form of a component QP (``protocol/qp.py``)::

    min ½|u|²   s.t.   lower_c ≤ g_c·u ≤ upper_c   for every constraint c

whose normals ``g_c`` are the unit vectors (the n bounds, first) and the rows of ``U`` (the m
rows, after them). A *working set* W holds constraints at one of their sides (+1 upper, −1
lower) and the Cholesky factor ``L`` of their normals' Gram matrix ``M_W = [g_c·g_c']``; its
equality optimum is ``u = Σ μ_c g_c`` with ``M_W μ = t_W`` (``t``: the sides' bounds). It is the
optimum of the whole problem when every ``μ_c`` has its side's sign (``μ ≥ 0`` at a lower
bound, ``≤ 0`` at an upper one: *dual feasible*) and no constraint outside W is violated.

The method (the dual active-set method of Goldfarb and Idnani, in the form DAQP uses for
least-distance problems): keep μ dual feasible; solve for ``μ*``; if ``μ*`` is dual feasible,
take it and add the most violated constraint, else step from μ towards ``μ*`` until a
multiplier reaches 0 and drop that constraint. A constraint whose normal depends on W's is
added by moving along the dependency (the primal point does not change) until a constraint of
W can leave. The dual objective grows at every step, so the method ends.

What makes it fast here: the working set of the last solve of the same rows and cells (the
warm start, almost always nearly right: rows are near-equalities and 99 % of them stay active)
is factorized in one block (the Gram matrix from the sparse rows, then LAPACK's Cholesky, in
:func:`protocol.qp.dual_solve`), not one constraint at a time; the rows are sparse (a few
percent of the classes), so products with ``U`` follow the nonzeros; and a dropped constraint
costs a rank-one update of the factor, row by row in memory order.

Its rounding never reaches the bytes: :func:`protocol.qp.solve` reads the active set off the
answer and polishes it (``qp.polish``), exactly as it does DAQP's, so the kernels may use
reassociating float arithmetic (``fastmath`` below).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# re-association and fused multiply-adds: vectorised triangular solves; no assumption about
# NaN or infinities (the step lengths start at infinity)
FAST = {"reassoc", "contract"}
OPTIMAL, ITERATIONS, INFEASIBLE, STALLED = 1, 0, -1, -2


@njit(cache=True)
def csr_rows(u):
    """The nonzeros of ``u``'s rows: (row pointers, column indices, values)."""
    m, n = u.shape
    ptr = np.zeros(m + 1, np.int64)
    for i in range(m):
        count = 0
        for j in range(n):
            if u[i, j] != 0.0:
                count += 1
        ptr[i + 1] = ptr[i] + count
    idx = np.empty(ptr[m], np.int64)
    val = np.empty(ptr[m])
    p = 0
    for i in range(m):
        for j in range(n):
            if u[i, j] != 0.0:
                idx[p] = j
                val[p] = u[i, j]
                p += 1
    return ptr, idx, val


@njit(cache=True)
def gram(u, ptr, idx, val, ws):
    """``M_W``: the normals' inner products for the constraints ``ws`` (in that order)."""
    n = u.shape[1]
    k = ws.size
    g = np.zeros((k, k))
    scratch = np.zeros(n)
    for a in range(k):
        ca = ws[a]
        if ca < n:  # a bound: its unit vector
            g[a, a] = 1.0
            for b in range(a + 1, k):
                if ws[b] >= n:
                    g[a, b] = g[b, a] = u[ws[b] - n, ca]
            continue
        ra = ca - n
        for p in range(ptr[ra], ptr[ra + 1]):
            scratch[idx[p]] = val[p]
        for b in range(a, k):
            if ws[b] < n:
                continue
            rb = ws[b] - n
            s = 0.0
            for p in range(ptr[rb], ptr[rb + 1]):
                s += val[p] * scratch[idx[p]]
            g[a, b] = g[b, a] = s
        for p in range(ptr[ra], ptr[ra + 1]):
            scratch[idx[p]] = 0.0
    return g


@njit(cache=True)
def _products(u, ptr, idx, val, c, scratch):
    """``g_c·g_c'`` for every constraint ``c'`` (bounds, then rows); ``scratch`` (n zeros) is
    left as it was found."""
    m, n = u.shape
    out = np.zeros(n + m)
    if c < n:
        out[c] = 1.0
        for i in range(m):
            out[n + i] = u[i, c]
        return out
    r = c - n
    for p in range(ptr[r], ptr[r + 1]):
        out[idx[p]] = val[p]
        scratch[idx[p]] = val[p]
    for i in range(m):
        s = 0.0
        for p in range(ptr[i], ptr[i + 1]):
            s += val[p] * scratch[idx[p]]
        out[n + i] = s
    for p in range(ptr[r], ptr[r + 1]):
        scratch[idx[p]] = 0.0
    return out


@njit(cache=True, fastmath=FAST)
def _forward(fac, k, b, out):
    """``L out = b`` (L lower triangular, row-major, its first k rows)."""
    for i in range(k):
        s = b[i]
        for j in range(i):
            s -= fac[i, j] * out[j]
        out[i] = s / fac[i, i]


@njit(cache=True, fastmath=FAST)
def _solve(fac, k, t, out):
    """``L Lᵀ out = t``: forward by rows, then back by rows (each row an axpy)."""
    _forward(fac, k, t, out)
    for i in range(k - 1, -1, -1):
        xi = out[i] / fac[i, i]
        out[i] = xi
        for j in range(i):
            out[j] -= fac[i, j] * xi


@njit(cache=True, fastmath=FAST)
def delete(fac, k, q):
    """Remove row and column ``q`` from the k×k factor ``L`` (``L Lᵀ = M``) in place.

    The rows below ``q`` lose their entry in column q: their factor becomes the Cholesky factor
    of ``L₂₂L₂₂ᵀ + v vᵀ`` (v that column), a rank-one update, applied row by row: each row
    takes the Givens rotations of the rows above it in order, so memory is read in order."""
    p = k - q - 1
    cs = np.empty(p)
    sn = np.empty(p)
    for jj in range(p):
        j = q + 1 + jj
        xj = fac[j, q]
        for ii in range(jj):
            i = q + 1 + ii
            lj = (fac[j, i] + sn[ii] * xj) / cs[ii]
            xj = cs[ii] * xj - sn[ii] * lj
            fac[j, i] = lj
        a = fac[j, j]
        r = np.sqrt(a * a + xj * xj)
        cs[jj] = r / a
        sn[jj] = xj / a
        fac[j, j] = r
    for i in range(q, k - 1):
        for j in range(q):
            fac[i, j] = fac[i + 1, j]
        for j in range(q, i + 1):
            fac[i, j] = fac[i + 1, j + 1]
        fac[i, i + 1] = 0.0
    for j in range(k):
        fac[k - 1, j] = 0.0


@njit(cache=True)
def _append(fac, k, b, norm2, sing_tol, r):
    """Append a constraint with inner products ``b`` (against W) and ``norm2`` (with itself)
    to the factor: True, or False (and ``r`` = L⁻¹b) if it depends on W's normals."""
    _forward(fac, k, b, r)
    d = norm2
    for i in range(k):
        d -= r[i] * r[i]
    if d <= sing_tol * norm2:
        return False
    for i in range(k):
        fac[k, i] = r[i]
    fac[k, k] = np.sqrt(d)
    return True


@njit(cache=True)
def least_distance(
    u, ptr, idx, val, upper, lower, state0, ws0, l0, primal_tol, dual_tol, sing_tol, iter_limit
):
    """The optimum of the least-distance problem (module docstring).

    ``state0`` (+1 / −1 / 0 per constraint) is the warm start; ``ws0`` those of its constraints
    that ``l0`` (lower, row-major) already factorizes, in order. Returns ``(u, λ, iterations,
    flag)`` with λ in DAQP's convention (positive at an upper bound, bounds first) and flag
    :data:`OPTIMAL`, :data:`ITERATIONS`, :data:`INFEASIBLE` or :data:`STALLED`."""
    m, n = u.shape
    nc = n + m
    kmax = n + 1
    fac = np.zeros((kmax, kmax))
    ws = np.empty(kmax, np.int64)  # the working set, in the factor's order
    side = np.empty(kmax, np.int64)
    t = np.zeros(kmax)
    mu = np.zeros(kmax)
    star = np.zeros(kmax)
    b = np.zeros(kmax)
    r = np.zeros(kmax)
    inw = np.zeros(nc, np.bool_)
    scratch = np.zeros(n)
    x = np.zeros(n)
    ux = np.zeros(m)
    # not a literal 0 (seeker._kernels' docstring: one compile per callee); typed for mypy
    k: int | np.int64 = np.int64(0)
    for i in range(ws0.size):
        for j in range(i + 1):
            fac[i, j] = l0[i, j]
        c = ws0[i]
        ws[i], side[i] = c, (1 if state0[c] > 0 else -1)
        t[i] = upper[c] if state0[c] > 0 else lower[c]
        inw[c] = True
        k += 1
    for c in range(nc):  # the rest of the warm start, one at a time (dependent ones skipped)
        if state0[c] == 0 or inw[c] or k >= n:
            continue
        col = _products(u, ptr, idx, val, c, scratch)
        for i in range(k):
            b[i] = col[ws[i]]
        if _append(fac, k, b, col[c], sing_tol, r):
            ws[k], side[k] = c, (1 if state0[c] > 0 else -1)
            t[k] = upper[c] if state0[c] > 0 else lower[c]
            mu[k] = 0.0
            inw[c] = True
            k += 1
    it = 0
    while it < iter_limit:
        it += 1
        _solve(fac, k, t, star)
        wrong = False
        for i in range(k):
            if side[i] * star[i] > dual_tol:
                wrong = True
                break
        if wrong:  # step towards μ*, dropping the first constraint whose multiplier hits 0
            alpha = 1.0
            q: int | np.int64 = np.int64(-1)
            for i in range(k):
                step = star[i] - mu[i]
                if side[i] * step > 0.0 and side[i] * star[i] > dual_tol:
                    a = -mu[i] / step
                    if a < alpha:
                        alpha, q = a, i
            if q < 0:
                return x, np.zeros(nc), it, STALLED
            for i in range(k):
                mu[i] += alpha * (star[i] - mu[i])
            inw[ws[q]] = False
            delete(fac, k, q)
            for i in range(q, k - 1):
                ws[i], side[i], t[i], mu[i] = ws[i + 1], side[i + 1], t[i + 1], mu[i + 1]
            k -= 1
            continue
        for i in range(k):
            mu[i] = star[i]
        x[:] = 0.0
        for i in range(k):
            c = ws[i]
            if c < n:
                x[c] += mu[i]
            else:
                for p in range(ptr[c - n], ptr[c - n + 1]):
                    x[idx[p]] += mu[i] * val[p]
        for i in range(m):
            s = 0.0
            for p in range(ptr[i], ptr[i + 1]):
                s += val[p] * x[idx[p]]
            ux[i] = s
        # the most violated constraint outside W
        worst, add_side = primal_tol, 0
        add: int | np.int64 = np.int64(-1)
        for c in range(nc):
            if inw[c]:
                continue
            v = x[c] if c < n else ux[c - n]
            if v - upper[c] > worst:
                worst, add, add_side = v - upper[c], c, 1
            elif lower[c] - v > worst:
                worst, add, add_side = lower[c] - v, c, -1
        if add < 0:
            lam = np.zeros(nc)
            for i in range(k):
                lam[ws[i]] = -mu[i]
            return x, lam, it, OPTIMAL
        col = _products(u, ptr, idx, val, add, scratch)
        for i in range(k):
            b[i] = col[ws[i]]
        start = 0.0  # the new constraint's multiplier
        if not _append(fac, k, b, col[add], sing_tol, r):
            # g_add = Σ ρ_c g_c over W: raise its multiplier by τ and lower W's by τρ (x does
            # not move) until one of W's reaches 0; that one leaves
            rho = np.empty(k)
            _solve(fac, k, b, rho)
            tau = np.inf
            q = np.int64(-1)
            for i in range(k):
                if add_side * rho[i] * side[i] > 1e-14:
                    ti = -mu[i] / (add_side * rho[i])
                    if ti < tau:
                        tau, q = ti, i
            if q < 0:
                return x, np.zeros(nc), it, INFEASIBLE
            for i in range(k):
                mu[i] += add_side * tau * rho[i]
            inw[ws[q]] = False
            delete(fac, k, q)
            for i in range(q, k - 1):
                ws[i], side[i], t[i], mu[i] = ws[i + 1], side[i + 1], t[i + 1], mu[i + 1]
            k -= 1
            for i in range(k):
                b[i] = col[ws[i]]
            if not _append(fac, k, b, col[add], sing_tol, r):
                return x, np.zeros(nc), it, STALLED
            start = -add_side * tau
        ws[k], side[k] = add, add_side
        t[k] = upper[add] if add_side > 0 else lower[add]
        mu[k] = start
        inw[add] = True
        k += 1
    return x, np.zeros(nc), it, ITERATIONS
