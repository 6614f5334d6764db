"""Square sensing windows on the map (both robots sit at the centre of theirs)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

Cell = tuple[int, int]


def window_cells(center: Cell, size: int, shape: tuple[int, int]) -> npt.NDArray[np.int64]:
    """Flat indices, row-major, of the in-map cells of the ``size``×``size`` window at ``center``."""
    half = size // 2
    r = np.arange(max(center[0] - half, 0), min(center[0] + half + 1, shape[0]))
    c = np.arange(max(center[1] - half, 0), min(center[1] + half + 1, shape[1]))
    return (r[:, None] * shape[1] + c[None, :]).ravel().astype(np.int64)
