"""protocol.qp (not wired into the decoder yet): Clarabel's optimum, whatever the warm start."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import qp
from protocol.decoder import solve_box_qp


def _problem(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    m, n = int(rng.integers(1, 12)), int(rng.integers(1, 16))
    a = (rng.random((m, n)) < 0.4) * rng.integers(1, 5, (m, n)).astype(float)
    a[:, ~a.any(axis=0)] = 1.0  # every variable in some row
    truth = np.where(rng.random(n) < 0.3, rng.integers(0, 2, n), rng.random(n))
    tol = rng.random(m) * 0.3
    lo, hi = a @ truth - tol, a @ truth + tol  # feasible: the truth satisfies every row
    return a, lo, hi, rng.integers(1, 5, n).astype(float)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1))
def test_matches_clarabel_and_ignores_the_warm_start(seed: int, warm_seed: int) -> None:
    a, lo, hi, w = _problem(seed)
    ref = np.clip(solve_box_qp(sp.csc_matrix(a), lo, hi, w), 0.0, 1.0)
    cold = qp.solve(a, lo, hi, w, lambda: ref)
    rng = np.random.default_rng(warm_seed)
    rows0 = rng.integers(-1, 2, a.shape[0]).astype(np.int8)
    cols0 = rng.integers(-1, 2, a.shape[1]).astype(np.int8)
    warm = qp.solve(a, lo, hi, w, lambda: ref, rows0, cols0)
    assert np.abs(cold.x - ref).max() <= 1e-6
    assert cold.x.tobytes() == warm.x.tobytes()  # the result does not depend on the history
    ax = a @ cold.x
    assert (ax >= lo - 1e-7).all() and (ax <= hi + 1e-7).all()


def test_a_known_optimum() -> None:
    # x1 + x2 in [1.5, 1.6] with weights 1 and 3: the lighter variable moves more
    a = np.array([[1.0, 1.0]])
    res = qp.solve(a, np.array([1.5]), np.array([1.6]), np.array([1.0, 3.0]), lambda: 1 / 0)
    assert res.method == "active-set"
    np.testing.assert_allclose(res.x, [0.5 + 0.5 * 0.75, 0.5 + 0.5 * 0.25], atol=1e-12)


def test_nested_rows_dependent_at_the_optimum() -> None:
    # a coarse row that is the sum of two fine rows, all three tight: the PDAS iteration stalls
    # on such dependent working sets; the dual method must solve it exactly, without Clarabel
    a = np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0]])
    lo, hi = np.array([1.6, 1.6, 3.0]), np.array([1.7, 1.7, 3.3])
    w = np.array([1.0, 2.0, 1.0, 3.0])
    res = qp.solve(a, lo, hi, w, lambda: 1 / 0)
    ref = np.clip(solve_box_qp(sp.csc_matrix(a), lo, hi, w), 0.0, 1.0)
    assert res.method == "active-set"
    assert np.abs(res.x - ref).max() <= 1e-6
