"""The encoder: Algorithm 1, choosing the abstraction that minimises eq. ``encoder``.

``J(θ) = ||W ∘ (x̃ − x̂(θ))||² + λ₀·n_θ`` where ``x̃`` is what the Supporter has sensed so far (J
sums over those cells only, DESIGN.md §4), ``x̂(θ)`` is what the Seeker's decoder will
reconstruct if θ is sent (computed with the same normative decoder over the Supporter's mirror of
the Seeker's knowledge) and ``n_θ = k_θ·n_m + n_i``. Ties go to the lowest template index.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from protocol.codebook import Codebook, IndexArray
from protocol.decoder import Decoder
from protocol.knowledge import Knowledge, Rows
from protocol.quantize import quantize

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Choice:
    """The selected abstraction θ*, its blocks and levels, its bits and the costs of every θ."""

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
    seen = np.isfinite(sensed)
    w2 = np.where(seen, weights.ravel() ** 2, 0.0)
    truth = np.where(seen, sensed, 0.0)
    n_i = codebook.index_bits
    best: Choice | None = None
    costs = []
    distortion: dict[bytes, float] = {}  # templates that send the same rows decode the same map
    for theta in range(len(codebook)):
        blocks, lv = candidate(codebook, theta, center, mirror, sensed)
        bits = len(blocks) * mirror.n_m + n_i
        if len(codebook) == 1:  # nothing to choose: skip the decode
            return Choice(theta, blocks, lv, bits, (0.0,))
        rows = Rows.from_blocks(blocks, lv)
        key = rows.ptr.tobytes() + rows.cells.tobytes() + rows.levels.tobytes()
        if key not in distortion:
            x = decoder.decode(mirror, rows).x
            err = np.where(seen, truth - np.nan_to_num(x, nan=0.0), 0.0)
            distortion[key] = float(np.dot(w2, err * err))
        j = distortion[key] + lambda0 * bits
        costs.append(j)
        if best is None or j < min(costs[:-1]):
            best = Choice(theta, blocks, lv, bits, ())
    assert best is not None
    return Choice(best.theta, best.blocks, best.levels, best.bits, tuple(costs))
