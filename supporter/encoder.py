"""The encoder: Algorithm 1, choosing the abstraction that minimises eq. ``encoder``.

``J(θ) = ||W ∘ (x̃ − x̂(θ))||² + λ₀·n_θ`` where ``x̃`` is what the Supporter has sensed so far (J
sums over those cells only, DESIGN.md §4), ``x̂(θ)`` is what the Seeker's decoder will
reconstruct if θ is sent (computed with the same normative decoder over the Supporter's mirror of
the Seeker's knowledge) and ``n_θ = k_θ·n_m + n_i``. Ties go to the lowest template index.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from protocol.codebook import Codebook, IndexArray
from protocol.decoder import Decoder, Partial
from protocol.knowledge import Knowledge, Rows
from protocol.quantize import quantize

FloatArray = npt.NDArray[np.float64]
# relative slack on the pruning test, far above the rounding of two dot products over one map
BOUND_MARGIN = 1e-9


@dataclass(frozen=True, slots=True)
class Choice:
    """The selected abstraction θ*, its blocks and levels, its bits and the cost J of every θ
    (``inf`` for a template pruned because its bandwidth term alone exceeds the best J)."""

    theta: int
    blocks: list[IndexArray]
    levels: npt.NDArray[np.int64]
    bits: int
    costs: tuple[float, ...]


def candidate(
    codebook: Codebook, theta: int, center: tuple[int, int], mirror: Knowledge, sensed: FloatArray
) -> tuple[list[IndexArray], npt.NDArray[np.int64]]:
    """Abstractions(L_B, θ): the blocks θ sends now and their quantized means."""
    blocks = codebook.sent_blocks(theta, center, mirror.shape, mirror.known)
    means = np.array([sensed[b].mean() for b in blocks])
    return blocks, quantize(np.clip(means, 0.0, 1.0), mirror.n_m)


def prefetch(
    codebook: Codebook,
    center: tuple[int, int],
    mirror: Knowledge,
    decoder: Decoder,
    sensed: FloatArray,
) -> None:
    """Decode the candidate :func:`choose` evaluates first (the fewest bits, then the lowest θ;
    it is never pruned), so that its components are in ``decoder``'s cache."""
    if len(codebook) == 1:
        return  # choose() decodes nothing
    sent = [
        len(codebook.sent_blocks(t, center, mirror.shape, mirror.known))
        for t in range(len(codebook))
    ]
    first = _cheapest_first(_bits(codebook, sent, mirror.n_m))[0]
    blocks, lv = candidate(codebook, first, center, mirror, sensed)
    decoder.decode(mirror, Rows.from_blocks(blocks, lv))


def choose(
    codebook: Codebook,
    center: tuple[int, int],
    mirror: Knowledge,
    decoder: Decoder,
    sensed: FloatArray,
    weights: FloatArray,
    lambda0: float,
) -> Choice:
    """Lines 4–11 of Algorithm 1: try every θ with the mirrored decoder, keep the cheapest."""
    candidates = [
        candidate(codebook, theta, center, mirror, sensed) for theta in range(len(codebook))
    ]
    bits = _bits(codebook, [len(blocks) for blocks, _ in candidates], mirror.n_m)
    if len(codebook) == 1:  # nothing to choose: skip the decode
        return Choice(0, candidates[0][0], candidates[0][1], bits[0], (0.0,))
    seen = np.isfinite(sensed)
    w2 = np.where(seen, weights.ravel() ** 2, 0.0)
    truth = np.where(seen, sensed, 0.0)
    costs = [math.inf] * len(codebook)
    best = (math.inf, len(codebook))  # (J, θ): lowest J, then lowest θ
    distortion: dict[bytes, float] = {}  # templates that send the same rows decode the same map
    base = decoder.base(mirror)  # the mirror's components, shared by every candidate
    # cheapest first: J(θ) >= λ₀ n_θ, so a template whose bandwidth alone exceeds the best J so
    # far cannot win and is not decoded (exact pruning; its cost is reported as inf)
    for theta in _cheapest_first(bits):
        if lambda0 * bits[theta] > best[0]:
            continue
        blocks, lv = candidates[theta]
        rows = Rows.from_blocks(blocks, lv)
        key = rows.ptr.tobytes() + rows.cells.tobytes() + rows.levels.tobytes()
        if key not in distortion:
            part = base.with_rows(rows)
            if part.pending and _bound(part, w2, truth, seen) + lambda0 * bits[theta] > best[0] * (
                1.0 + BOUND_MARGIN
            ):
                continue  # cannot win even if its unsolved cells were reconstructed exactly
            x = decoder.complete(part).x
            err = np.where(seen, truth - np.nan_to_num(x, nan=0.0), 0.0)
            distortion[key] = float(np.dot(w2, err * err))
        costs[theta] = distortion[key] + lambda0 * bits[theta]
        best = min(best, (costs[theta], theta))
    theta = best[1]
    return Choice(theta, candidates[theta][0], candidates[theta][1], bits[theta], tuple(costs))


def _bits(codebook: Codebook, blocks_sent: list[int], n_m: int) -> list[int]:
    """``n_θ = k_θ·n_m + n_i`` for every θ, from the number of blocks each sends."""
    return [k * n_m + codebook.index_bits for k in blocks_sent]


def _cheapest_first(bits: list[int]) -> list[int]:
    """The order :func:`choose` tries templates in: fewest bits, then lowest θ."""
    return sorted(range(len(bits)), key=lambda t: (bits[t], t))


def _bound(part: Partial, w2: FloatArray, truth: FloatArray, seen: npt.NDArray[np.bool_]) -> float:
    """A lower bound of the distortion: the exact terms of every cell whose value is known.

    The cells of unsolved components count 0, the least a squared error can be, so the bound
    never exceeds the distortion the QPs would give: pruning on it is exact.
    """
    err = np.where(seen, truth - np.nan_to_num(part.x, nan=0.0), 0.0)
    err[part.pending_cells()] = 0.0
    return float(np.dot(w2, err * err))
