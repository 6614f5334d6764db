"""The path converter: cell weights from the Seeker's path (eq. ``path_weights_stand``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from scipy.ndimage import distance_transform_edt
from scipy.spatial import cKDTree

IndexArray = npt.NDArray[np.int64]
# below this many map cells per cell asked for, the whole-map transform beats the k-d tree
EDT_CELLS_PER_QUERY = 16


def path_weights(
    path: Sequence[tuple[int, int]], shape: tuple[int, int], sigma: float
) -> npt.NDArray[np.float64]:
    """``w(p) = max_{q ∈ π} exp(−||p − q||² / 2σ²)`` for every cell ``p`` (2-D array).

    The max over path cells of a decreasing function of distance is that function of the distance
    to the nearest path cell, which the Euclidean distance transform gives exactly. The
    reference for :func:`path_weights_at`, which the Supporter uses.
    """
    off_path = np.ones(shape, dtype=bool)
    for r, c in path:
        off_path[r, c] = False
    if off_path.all():
        return np.zeros(shape)
    d = distance_transform_edt(off_path)
    return np.asarray(np.exp(-(d**2) / (2.0 * sigma**2)), dtype=np.float64)


def path_weights_at(
    path: Sequence[tuple[int, int]], cells: IndexArray, shape: tuple[int, int], sigma: float
) -> npt.NDArray[np.float64]:
    """:func:`path_weights` at the flat ``cells`` only (J needs the sensed cells, DESIGN.md §4).

    A k-d tree over the path finds each cell's nearest path cell; the distance is then formed
    as the transform forms it, ``sqrt(dr² + dc²)`` from integers, so the values are the same to
    the bit, for the work of the cells asked for instead of the whole map.
    """
    cells = np.asarray(cells, dtype=np.int64)
    if not len(path) or not cells.size:
        return np.zeros(cells.size)
    if shape[0] * shape[1] <= EDT_CELLS_PER_QUERY * cells.size:  # a small map: the EDT is cheaper
        return path_weights(path, shape, sigma).ravel()[cells]
    pts = np.asarray(path, dtype=np.int64).reshape(-1, 2)
    r, c = np.divmod(cells, shape[1])
    _, nearest = cKDTree(pts).query(np.stack((r, c), axis=1), k=1)
    dr, dc = r - pts[nearest, 0], c - pts[nearest, 1]
    d = np.sqrt((dr * dr + dc * dc).astype(np.float64))
    return np.asarray(np.exp(-(d**2) / (2.0 * sigma**2)), dtype=np.float64)
