"""The decoder (eq. decod_paper) against an independent, exact formulation of the same QP."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.decoder import Decoder, decode_reference
from protocol.knowledge import Knowledge, Rows
from protocol.quantize import half_step, quantize


def brute_force(k: Knowledge) -> np.ndarray:
    """Exact optimum by enumerating faces of the polytope.

    The projection of ½·1 onto a polytope is the projection onto the affine hull of the face
    that contains it, and that point is feasible; every other feasible face projection is no
    closer. So the closest feasible face projection is the optimum.
    """
    unknown = np.flatnonzero(~k.fixed)
    pos = {int(c): i for i, c in enumerate(unknown)}
    tol = half_step(k.n_m)
    rows_a, lo, hi = [], [], []
    for r in range(len(k.rows)):
        cells = k.rows.cells[k.rows.ptr[r] : k.rows.ptr[r + 1]]
        o = k.rows.levels[r] / ((1 << k.n_m) - 1)
        fixed_sum = sum(k.values[c] for c in cells if k.fixed[c])
        a = np.zeros(unknown.size)
        for c in cells:
            if not k.fixed[c]:
                a[pos[int(c)]] = 1.0
        if a.any():
            rows_a.append(a)
            lo.append(cells.size * (o - tol) - fixed_sum)
            hi.append(cells.size * (o + tol) - fixed_sum)
    a_mat = np.array(rows_a).reshape(len(rows_a), unknown.size)
    n, m = unknown.size, len(rows_a)
    best, best_x = np.inf, None
    for vs in itertools.product((None, 0.0, 1.0), repeat=n):
        for rs in itertools.product((None, "lo", "hi"), repeat=m):
            eq_a, eq_b = [], []
            for j, v in enumerate(vs):
                if v is not None:
                    e = np.zeros(n)
                    e[j] = 1
                    eq_a.append(e)
                    eq_b.append(v)
            for r, s in enumerate(rs):
                if s is not None:
                    eq_a.append(a_mat[r])
                    eq_b.append(lo[r] if s == "lo" else hi[r])
            x = np.full(n, 0.5)
            if eq_a:
                g, h = np.array(eq_a), np.array(eq_b)
                lam = np.linalg.lstsq(g @ g.T, g @ x - h, rcond=None)[0]
                x = x - g.T @ lam
                if np.abs(g @ x - h).max() > 1e-9:
                    continue  # inconsistent face
            ax = a_mat @ x if m else np.zeros(0)
            if (
                (x < -1e-12).any()
                or (x > 1 + 1e-12).any()
                or (m and ((ax < np.array(lo) - 1e-12).any() or (ax > np.array(hi) + 1e-12).any()))
            ):
                continue
            d = float(((x - 0.5) ** 2).sum())
            if d < best:
                best, best_x = d, x
    out = np.full(k.size, 0.5)
    out[k.fixed] = k.values[k.fixed]
    assert best_x is not None
    out[unknown] = best_x
    return out


def random_knowledge(rng: np.random.Generator, size: int = 9, max_unknown: int = 4) -> Knowledge:
    n_m = int(rng.integers(2, 13))
    k = Knowledge((3, 3), n_m)
    truth = np.where(rng.random(size) < 0.3, rng.integers(0, 2, size), rng.random(size)).astype(
        float
    )
    fixed = rng.choice(size, size=size - max_unknown, replace=False)
    k.measure(fixed, truth[fixed])
    for _ in range(int(rng.integers(1, 4))):
        block = rng.choice(size, size=int(rng.integers(1, 6)), replace=False)
        k.add_rows([block], quantize([truth[block].mean()], n_m))
    return k


@pytest.mark.parametrize("seed", range(60))
def test_decoder_matches_exact_enumeration(seed: int) -> None:
    k = random_knowledge(np.random.default_rng(seed))
    assert np.abs(Decoder().decode(k).x - brute_force(k)).max() < 1e-6


@pytest.mark.parametrize("seed", range(20))
def test_decoder_matches_naive_whole_problem_qp(seed: int) -> None:
    rng = np.random.default_rng(1000 + seed)
    k = Knowledge((8, 8), 12)
    truth = rng.random(64)
    f = rng.choice(64, size=10, replace=False)
    k.measure(f, truth[f])
    for _ in range(8):
        blocks = [rng.choice(64, size=int(rng.integers(1, 12)), replace=False) for _ in range(3)]
        k.add_rows(blocks, quantize([truth[b].mean() for b in blocks], 12))
    est = Decoder().decode(k)
    assert est.qp_solved >= 1
    # Clarabel's interior point stops ~1e-5 short of active bounds on the naive formulation
    assert np.abs(est.x - decode_reference(k)).max() < 1e-4


def test_truth_is_feasible_and_estimate_respects_constraints() -> None:
    rng = np.random.default_rng(5)
    k = Knowledge((6, 6), 12)
    truth = rng.random(36)
    blocks = [rng.choice(36, size=6, replace=False) for _ in range(5)]
    k.add_rows(blocks, quantize([truth[b].mean() for b in blocks], 12))
    x = Decoder().decode(k).x
    assert x.min() >= 0 and x.max() <= 1
    for b, q in zip(blocks, quantize([truth[b].mean() for b in blocks], 12), strict=True):
        assert abs(x[b].mean() - q / 4095) <= half_step(12) + 1e-7


def test_prior_and_fixed_cells() -> None:
    k = Knowledge((2, 2), 12)
    k.measure([0], [0.9])
    x = Decoder().decode(k).x
    assert x.tolist() == [0.9, 0.5, 0.5, 0.5]


def test_single_row_closed_form() -> None:
    # mean of 4 cells = 0.1 with one known 0.4: the other three share 0.0 each
    k = Knowledge((2, 2), 12)
    k.measure([0], [0.4])
    k.add_rows([np.array([0, 1, 2, 3])], quantize([0.1], 12))
    est = Decoder().decode(k)
    assert est.closed_form == 1 and est.qp_solved == 0
    assert np.allclose(est.x[1:], 0.0, atol=1e-3)
    level = quantize([0.1], 12)[0] / 4095
    assert abs(est.x.mean() - level) <= half_step(12) + 1e-12


def test_extra_rows_equal_adding_them() -> None:
    rng = np.random.default_rng(9)
    truth = rng.random(49)
    base = Knowledge((7, 7), 8)
    blocks = [rng.choice(49, size=7, replace=False) for _ in range(4)]
    base.add_rows(blocks[:2], quantize([truth[b].mean() for b in blocks[:2]], 8))
    extra_lv = quantize([truth[b].mean() for b in blocks[2:]], 8)
    dec = Decoder()
    via_extra = dec.decode(base, Rows.from_blocks(blocks[2:], extra_lv)).x
    full = base.copy()
    full.add_rows(blocks[2:], extra_lv)
    assert np.array_equal(via_extra, Decoder().decode(full).x)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_cache_gives_identical_results(seed: int) -> None:
    k = random_knowledge(np.random.default_rng(seed), size=9, max_unknown=6)
    dec = Decoder()
    first = dec.decode(k).x
    again = dec.decode(k)
    assert np.array_equal(first, again.x)
    assert again.qp_solved == 0


def _mirror_and_candidates(
    seed: int,
) -> tuple[Knowledge, list[Rows], np.ndarray]:
    """A 10x10 knowledge with overlapping history rows and a few candidate row sets."""
    rng = np.random.default_rng(seed)
    truth = np.where(rng.random(100) < 0.3, rng.integers(0, 2, 100), rng.random(100))
    k = Knowledge((10, 10), int(rng.integers(4, 13)))
    f = rng.choice(100, size=int(rng.integers(0, 30)), replace=False)
    k.measure(f, truth[f])
    for _ in range(int(rng.integers(0, 6))):
        cells = rng.permutation(100)[: int(rng.integers(4, 30))]
        blocks = np.array_split(cells, int(rng.integers(1, 5)))
        k.add_rows(blocks, quantize([truth[b].mean() for b in blocks], k.n_m))
    candidates = []
    for _ in range(4):
        cells = rng.permutation(100)[: int(rng.integers(1, 25))]
        blocks = [b for b in np.array_split(cells, int(rng.integers(1, 6))) if b.size]
        candidates.append(
            Rows.from_blocks(blocks, quantize([truth[b].mean() for b in blocks], k.n_m))
        )
    candidates.append(Rows.empty())
    return k, candidates, truth


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000))
def test_base_with_rows_is_prepare(seed: int) -> None:
    """The encoder's shortcut gives the very components, keys and values of a full prepare."""
    k, candidates, _ = _mirror_and_candidates(seed)
    base = Decoder().base(k)
    for extra in candidates:
        full, fast = Decoder().prepare(k, extra), base.with_rows(extra)
        assert sorted(c.key for c in fast.pending) == sorted(c.key for c in full.pending)
        assert fast.closed_form == full.closed_form
        solved_later = np.zeros(k.size, dtype=bool)
        solved_later[full.pending_cells()] = True
        assert np.array_equal(fast.x[~solved_later], full.x[~solved_later], equal_nan=True)
        assert np.array_equal(
            Decoder().complete(fast).x, Decoder().decode(k, extra).x, equal_nan=True
        )


def test_prepare_leaves_only_uncached_components_pending() -> None:
    k, candidates, _ = _mirror_and_candidates(10)
    dec = Decoder()
    part = dec.prepare(k, candidates[0])
    assert part.pending, "this instance needs a QP"
    x = dec.complete(part).x
    again = dec.prepare(k, candidates[0])
    assert again.pending == [] and again.cached == len(part.pending)
    assert np.array_equal(again.x, x, equal_nan=True)
