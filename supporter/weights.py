"""The path converter: cell weights from the Seeker's path (eq. ``path_weights_stand``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from scipy.ndimage import distance_transform_edt


def path_weights(
    path: Sequence[tuple[int, int]], shape: tuple[int, int], sigma: float
) -> npt.NDArray[np.float64]:
    """``w(p) = max_{q ∈ π} exp(−||p − q||² / 2σ²)`` for every cell ``p`` (2-D array).

    The max over path cells of a decreasing function of distance is that function of the distance
    to the nearest path cell, which the Euclidean distance transform gives exactly.
    """
    off_path = np.ones(shape, dtype=bool)
    for r, c in path:
        off_path[r, c] = False
    if off_path.all():
        return np.zeros(shape)
    d = distance_transform_edt(off_path)
    return np.asarray(np.exp(-(d**2) / (2.0 * sigma**2)), dtype=np.float64)
