"""The encoder: Algorithm 1, choosing the abstraction that minimises eq. ``encoder``.

``J(θ) = ||W ∘ (x̃ − x̂(θ))||² + λ₀·n_θ`` where ``x̃`` is what the Supporter has sensed so far (J
sums over those cells only, DESIGN.md §4), ``x̂(θ)`` is what the Seeker's decoder will
reconstruct if θ is sent (computed with the same normative decoder over the Supporter's mirror of
the Seeker's knowledge) and ``n_θ = k_θ·n_m + n_i``. Ties go to the lowest template index.
"""

from __future__ import annotations

import math
from collections.abc import Generator, Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from protocol.codebook import Codebook, IndexArray
from protocol.decoder import Base, Decoder, Partial, WarmState
from protocol.knowledge import Knowledge, Rows
from protocol.quantize import quantize

FloatArray = npt.NDArray[np.float64]
# relative slack on the pruning test, far above the rounding of two dot products over one map
BOUND_MARGIN = 1e-9


@dataclass(frozen=True, slots=True)
class Choice:
    """The selected abstraction θ*, its blocks and levels, its bits and the cost J of every θ
    (``inf`` for a template pruned because it cannot win; a template whose decode is in the cache
    already is evaluated instead, so which ones are ``inf`` may depend on the cache, θ* never)."""

    theta: int
    blocks: list[IndexArray]
    levels: npt.NDArray[np.int64]
    bits: int
    costs: tuple[float, ...]


def candidate(
    codebook: Codebook, theta: int, center: tuple[int, int], mirror: Knowledge, sensed: FloatArray
) -> tuple[list[IndexArray], npt.NDArray[np.int64]]:
    """Abstractions(L_B, θ): the blocks θ sends now and their quantized means."""
    at = codebook.sent_indices(theta, center, mirror.shape, mirror.known)
    every = codebook.block_means(theta, center, mirror.shape, sensed)  # None just when at is
    if at is None or every is None:  # the window crosses the map's border
        blocks = codebook.sent_blocks(theta, center, mirror.shape, mirror.known)
        means = _means(blocks, sensed)
    else:
        blocks, means = codebook.blocks_of(theta, center, mirror.shape, at), every[at]
    return blocks, quantize(np.clip(means, 0.0, 1.0), mirror.n_m)


def _means(blocks: list[IndexArray], sensed: FloatArray) -> FloatArray:
    """``[sensed[b].mean() for b in blocks]``, one ``mean(axis=1)`` per block size: a row of a
    C-ordered matrix is reduced exactly as the 1-D array of its values (same sums, same bits)."""
    means = np.empty(len(blocks))
    by_size: dict[int, list[int]] = {}
    for i, blk in enumerate(blocks):
        by_size.setdefault(blk.size, []).append(i)
    for size, at in by_size.items():
        if size == 0 or len(at) == 1:
            for i in at:
                means[i] = sensed[blocks[i]].mean()
            continue
        means[at] = sensed[np.stack([blocks[i] for i in at])].mean(axis=1)
    return means


@dataclass(frozen=True, slots=True)
class Candidates:
    """Every template at one Supporter position over one mirror: its blocks, quantized levels
    and ``n_θ``, and the mirror split into components once (``None`` with a single template,
    which is never decoded). What :func:`choose` needs before it knows the Seeker's path."""

    mirror: Knowledge
    blocks: list[list[IndexArray]]
    levels: list[npt.NDArray[np.int64]]
    bits: list[int]
    base: Base | None

    def rows(self, theta: int) -> Rows:
        return Rows.from_blocks(self.blocks[theta], self.levels[theta])

    def order(self) -> list[int]:
        """The order :func:`choose` tries templates in: fewest bits, then lowest θ."""
        return sorted(range(len(self.bits)), key=lambda t: (self.bits[t], t))


def candidates(
    codebook: Codebook,
    center: tuple[int, int],
    mirror: Knowledge,
    decoder: Decoder,
    sensed: FloatArray,
) -> Candidates:
    """Lines 4–6 of Algorithm 1 for every θ: what each would send, and what it costs in bits."""
    sent = [candidate(codebook, theta, center, mirror, sensed) for theta in range(len(codebook))]
    bits = _bits(codebook, [len(blocks) for blocks, _ in sent], mirror.n_m)
    base = decoder.base(mirror) if len(codebook) > 1 else None
    return Candidates(mirror, [b for b, _ in sent], [lv for _, lv in sent], bits, base)


def decode_all(ready: Candidates, decoder: Decoder) -> Iterator[None]:
    """Decode every template of ``ready`` into ``decoder``'s cache, in :func:`choose`'s order,
    yielding after each unit of work (one candidate's components, then each of its QPs).

    Speculative work for idle time: a later :func:`choose` over the same mirror finds these
    decodes in the content-keyed cache. Nothing else changes, and stopping at any yield is safe.
    """
    if ready.base is None:
        return
    done: set[bytes] = set()
    warm0 = decoder.checkpoint()  # each from the memory it began with, as choose_steps does
    try:
        for theta in ready.order():
            rows = ready.rows(theta)
            key = _rows_key(rows)
            if key in done:
                continue
            done.add(key)
            part = ready.base.with_rows(rows)
            yield
            if part.pending:
                decoder.rollback(warm0)
            for comp in part.pending:
                decoder.solve(comp)
                yield
    finally:  # and the memory it began with is left for the real choice (speed only)
        decoder.rollback(warm0)


def choose(
    codebook: Codebook,
    center: tuple[int, int],
    mirror: Knowledge,
    decoder: Decoder,
    sensed: FloatArray,
    weights: FloatArray,
    lambda0: float,
    cells: IndexArray | None = None,
) -> Choice:
    """Lines 4–11 of Algorithm 1: try every θ with the mirrored decoder, keep the cheapest.

    ``weights`` is the map of path weights, or, with ``cells`` (the flat indices of every cell
    sensed so far, sorted), the weights of those cells only: J sums over them, so the error is
    then formed over them instead of the whole map (same choice, a cost that follows the sensed
    area rather than the map's size).
    """
    ready = candidates(codebook, center, mirror, decoder, sensed)
    return choose_from(ready, decoder, sensed, weights, lambda0, cells)


def choose_from(
    ready: Candidates,
    decoder: Decoder,
    sensed: FloatArray,
    weights: FloatArray,
    lambda0: float,
    cells: IndexArray | None = None,
) -> Choice:
    """:func:`choose` over candidates computed beforehand (lines 7–11 of Algorithm 1)."""
    steps = choose_steps(ready, decoder, sensed, weights, lambda0, cells)
    while True:
        try:
            next(steps)
        except StopIteration as done:
            return done.value


def choose_steps(
    ready: Candidates,
    decoder: Decoder,
    sensed: FloatArray,
    weights: FloatArray,
    lambda0: float,
    cells: IndexArray | None = None,
) -> Generator[None, None, Choice]:
    """:func:`choose_from`, yielding after each QP (for speculative work); returns the choice."""
    bits = ready.bits
    if ready.base is None:  # nothing to choose: skip the decode
        return Choice(0, ready.blocks[0], ready.levels[0], bits[0], (0.0,))
    if cells is None:
        cells = np.flatnonzero(np.isfinite(sensed))
        weights = weights.ravel()[cells]
    w2 = np.asarray(weights, dtype=np.float64) ** 2
    truth = sensed[cells]
    costs = [math.inf] * len(bits)
    best = (math.inf, len(bits))  # (J, θ): lowest J, then lowest θ
    distortion: dict[bytes, float] = {}  # templates that send the same rows decode the same map
    warm0 = decoder.checkpoint()  # every candidate's QPs warm-start from the tick's memory
    after: dict[bytes, WarmState] = {}  # and the winner's memory is kept (speed only)
    key_of: dict[int, bytes] = {}
    # cheapest first: J(θ) >= λ₀ n_θ, so a template whose bandwidth alone exceeds the best J so
    # far cannot win and is not decoded (exact pruning; its cost is reported as inf)
    for theta in ready.order():
        if lambda0 * bits[theta] > best[0]:
            continue
        rows = ready.rows(theta)
        key = key_of[theta] = _rows_key(rows)
        if key not in distortion:
            part = ready.base.with_rows(rows)
            if part.pending and _bound(part, w2, truth, cells) + lambda0 * bits[theta] > best[0] * (
                1.0 + BOUND_MARGIN
            ):
                continue  # cannot win even if its unsolved cells were reconstructed exactly
            if part.pending:
                decoder.rollback(warm0)
            for comp in part.pending:
                part.x[comp.var_ids] = decoder.solve(comp)
                yield
            if part.pending:
                after[key] = decoder.checkpoint()
            err = truth - _known(part.x, cells)
            distortion[key] = float(np.dot(w2, err * err))
        costs[theta] = distortion[key] + lambda0 * bits[theta]
        best = min(best, (costs[theta], theta))
    theta = best[1]
    decoder.rollback(after.get(key_of.get(theta, b""), warm0))
    return Choice(theta, ready.blocks[theta], ready.levels[theta], bits[theta], tuple(costs))


def _known(x: FloatArray, cells: IndexArray) -> FloatArray:
    """``np.nan_to_num(x[cells], nan=0.0)`` for an ``x`` in [0, 1] or NaN (a cheaper call)."""
    out = x[cells]
    out[np.isnan(out)] = 0.0
    return out


def _rows_key(rows: Rows) -> bytes:
    return rows.ptr.tobytes() + rows.cells.tobytes() + rows.levels.tobytes()


def _bits(codebook: Codebook, blocks_sent: list[int], n_m: int) -> list[int]:
    """``n_θ = k_θ·n_m + n_i`` for every θ, from the number of blocks each sends."""
    return [k * n_m + codebook.index_bits for k in blocks_sent]


def _bound(part: Partial, w2: FloatArray, truth: FloatArray, cells: IndexArray) -> float:
    """A lower bound of the distortion over the sensed ``cells`` (sorted): the exact terms of
    every cell whose value is known.

    The cells of unsolved components count 0, the least a squared error can be, so the bound
    never exceeds the distortion the QPs would give: pruning on it is exact.
    """
    err = truth - _known(part.x, cells)
    pending = part.pending_cells()  # located in the sorted ``cells``: work follows the rows
    at = np.minimum(np.searchsorted(cells, pending), max(cells.size - 1, 0))
    if cells.size:
        err[at[cells[at] == pending]] = 0.0
    return float(np.dot(w2, err * err))
