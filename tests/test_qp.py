"""protocol.qp: the exact optimum (KKT-certified), the same bytes whatever the warm start."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import _dual, qp
from protocol.decoder import solve_box_qp


def _problem(
    seed: int, max_rows: int = 12, max_vars: int = 16
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    m, n = int(rng.integers(1, max_rows)), int(rng.integers(1, max_vars))
    a = (rng.random((m, n)) < 0.4) * rng.integers(1, 5, (m, n)).astype(float)
    a[:, ~a.any(axis=0)] = 1.0  # every variable in some row
    truth = np.where(rng.random(n) < 0.3, rng.integers(0, 2, n), rng.random(n))
    tol = rng.random(m) * 0.3
    lo, hi = a @ truth - tol, a @ truth + tol  # feasible: the truth satisfies every row
    return a, lo, hi, rng.integers(1, 5, n).astype(float)


def _no_fallback() -> np.ndarray:
    raise AssertionError("the exact solver fell back to Clarabel")


def _objective(x: np.ndarray, w: np.ndarray) -> float:
    return float(0.5 * np.sum(w * (x - 0.5) ** 2))


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1))
def test_exact_and_independent_of_the_warm_start(seed: int, warm_seed: int) -> None:
    a, lo, hi, w = _problem(seed)
    ref = np.clip(solve_box_qp(sp.csc_matrix(a), lo, hi, w), 0.0, 1.0)
    cold = qp.solve(a, lo, hi, w, _no_fallback)
    rng = np.random.default_rng(warm_seed)
    rows0 = rng.integers(-1, 2, a.shape[0]).astype(np.int8)
    cols0 = rng.integers(-1, 2, a.shape[1]).astype(np.int8)
    warm = qp.solve(a, lo, hi, w, _no_fallback, rows0, cols0)
    assert cold.x.tobytes() == warm.x.tobytes()  # the result does not depend on the history
    again = qp.solve(a, lo, hi, w, _no_fallback, cold.rows, cold.cols)  # its own working set
    assert again.x.tobytes() == cold.x.tobytes()
    ax = a @ cold.x
    assert (ax >= lo - 1e-9).all() and (ax <= hi + 1e-9).all()
    assert (cold.x >= 0.0).all() and (cold.x <= 1.0).all()
    # Clarabel (an interior point, tolerance 1e-10) is close, and never better
    assert np.abs(cold.x - ref).max() <= 1e-4
    assert _objective(cold.x, w) <= _objective(ref, w) + 1e-9


def test_a_known_optimum() -> None:
    # x1 + x2 in [1.5, 1.6] with weights 1 and 3: the lighter variable moves more
    a = np.array([[1.0, 1.0]])
    res = qp.solve(a, np.array([1.5]), np.array([1.6]), np.array([1.0, 3.0]), _no_fallback)
    assert res.method == "dual"
    np.testing.assert_allclose(res.x, [0.5 + 0.5 * 0.75, 0.5 + 0.5 * 0.25], atol=1e-14)


def test_nested_rows_dependent_at_the_optimum() -> None:
    # a coarse row that is the sum of two fine rows, all three tight: a dependent active set,
    # which the polish must solve exactly (pivoted Cholesky), without Clarabel
    a = np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0]])
    lo, hi = np.array([1.6, 1.6, 3.2]), np.array([1.7, 1.7, 3.3])
    w = np.array([1.0, 2.0, 1.0, 3.0])
    res = qp.solve(a, lo, hi, w, _no_fallback)
    rows, _ = qp.canonical(a, lo, hi, res.x)
    assert (rows == -1).all()  # all three rows at lo: the coarse one is the sum of the fine
    # the optimum of each fine row alone, at its lo (1.6): closed form 0.5 + w⁻¹·λ
    # x = ½ + λ/w per fine row: 1 + λ(1 + ½) = 1.6 and 1 + λ(1 + ⅓) = 1.6
    np.testing.assert_allclose(res.x, [0.9, 0.7, 0.95, 0.65], atol=1e-14)


def test_matches_enumeration_of_active_sets() -> None:
    # the optimum is the polish of some active set; the feasible one of least cost is it
    for seed in range(25):
        a, lo, hi, w = _problem(seed, max_rows=4, max_vars=5)
        got = qp.solve(a, lo, hi, w, _no_fallback)
        best = np.inf
        for rs in itertools.product((-1, 0, 1), repeat=a.shape[0]):
            for cs in itertools.product((-1, 0, 1), repeat=a.shape[1]):
                x = qp.polish(a, lo, hi, w, np.array(rs, np.int8), np.array(cs, np.int8))
                ax = a @ x
                feasible = (ax >= lo - 1e-9).all() and (ax <= hi + 1e-9).all()
                if feasible and (x >= -1e-12).all() and (x <= 1 + 1e-12).all():
                    best = min(best, _objective(x, w))
        assert abs(_objective(got.x, w) - best) <= 1e-9


def test_falls_back_when_infeasible() -> None:
    # inconsistent rows (x1 + x2 ≥ 3 with x ≤ 1): DAQP reports it, the fallback answers
    a = np.array([[1.0, 1.0]])
    res = qp.solve(a, np.array([3.0]), np.array([3.5]), np.ones(2), lambda: np.array([1.0, 1.0]))
    assert res.method == "clarabel"
    assert res.x.tolist() == [1.0, 1.0]


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1))
def test_the_dual_method_gives_daqps_bytes(seed: int, warm_seed: int) -> None:
    # the own dual active-set method is tried first; DAQP, as before it, must give the same
    # bytes (both answers are polished on the active set read off them)
    a, lo, hi, w = _problem(seed, max_rows=20, max_vars=24)
    rng = np.random.default_rng(warm_seed)
    rows0 = rng.integers(-1, 2, a.shape[0]).astype(np.int8)
    cols0 = rng.integers(-1, 2, a.shape[1]).astype(np.int8)
    ours = qp.solve(a, lo, hi, w, _no_fallback, rows0, cols0)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(qp, "_dual", lambda *args: None)
        daqp_only = qp.solve(a, lo, hi, w, _no_fallback, rows0, cols0)
    assert daqp_only.method in ("warm", "cold")
    assert ours.x.tobytes() == daqp_only.x.tobytes()


def test_the_dual_method_starts_from_a_dependent_warm_set() -> None:
    # the nested rows all remembered at lo: their normals are dependent, so the block
    # factorization of the warm set fails and the method takes it one constraint at a time
    a = np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0]])
    lo, hi = np.array([1.6, 1.6, 3.2]), np.array([1.7, 1.7, 3.3])
    w = np.array([1.0, 2.0, 1.0, 3.0])
    rows0, cols0 = np.full(3, -1, dtype=np.int8), np.zeros(4, dtype=np.int8)
    res = qp.solve(a, lo, hi, w, _no_fallback, rows0, cols0)
    assert res.method == "dual"
    assert res.x.tobytes() == qp.solve(a, lo, hi, w, _no_fallback).x.tobytes()


def test_falls_back_to_daqp_when_the_dual_method_gives_up(monkeypatch) -> None:
    a, lo, hi, w = _problem(3)
    expected = qp.solve(a, lo, hi, w, _no_fallback)
    real = _dual.least_distance

    def no_iterations(*args):  # the same call with an iteration limit of 0
        return real(*args[:-1], 0)

    monkeypatch.setattr(_dual, "least_distance", no_iterations)
    res = qp.solve(a, lo, hi, w, _no_fallback)
    assert res.method == "cold" and res.x.tobytes() == expected.x.tobytes()


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 12))
def test_deleting_a_constraint_from_the_factor(seed: int, k: int) -> None:
    rng = np.random.default_rng(seed)
    g = rng.standard_normal((k, k + 2))
    m = g @ g.T
    q = int(rng.integers(0, k))
    factor = np.zeros((k + 1, k + 1))
    factor[:k, :k] = np.linalg.cholesky(m)
    _dual.delete(factor, k, q)
    keep = np.delete(np.arange(k), q)
    np.testing.assert_allclose(
        factor[: k - 1, : k - 1], np.linalg.cholesky(m[np.ix_(keep, keep)]), atol=1e-9
    )
    assert not factor[k - 1].any() and not np.triu(factor[: k - 1, : k - 1], 1).any()
