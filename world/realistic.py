"""The ``realistic`` map generator: a probabilistic floor plan, as a real mapper would see it.

The interior is split recursively into rooms (a BSP); some splits are a corridor between two
walls instead of a single wall. Each split gets one door, which makes the room graph a tree (dead
ends everywhere), then a fraction ``extra_doors`` of the walls gets a second door (loops). Rooms
get clutter (furniture, 0.7–1.0), uncertain patches (0.3–0.6, what a sonar or a glass wall leaves
in a map), and the whole map a light blur so walls have soft edges. Free space is 0–0.12, walls
0.85–1.0. Values are in [0, 1]; the same seed gives the same map.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .errors import MapError

FloatArray = npt.NDArray[np.float64]
MIN_SIZE = 16


def realistic(
    seed: int,
    size: tuple[int, int] = (64, 64),
    min_room: int = 7,
    extra_doors: float = 0.3,
    clutter: float = 0.5,
) -> FloatArray:
    """A ``size`` floor plan in [0, 1] (1 = wall), seeded."""
    rows, cols = size
    if rows < MIN_SIZE or cols < MIN_SIZE:
        raise MapError(f"realistic map size {size} is too small: both sides must be >= {MIN_SIZE}")
    if min_room < 4:
        raise MapError(f"realistic map min_room = {min_room} must be >= 4 cells")
    rng = np.random.default_rng(seed)
    wall = np.zeros((rows, cols), dtype=bool)
    wall[0, :] = wall[-1, :] = wall[:, 0] = wall[:, -1] = True
    door = np.zeros_like(wall)
    rooms: list[tuple[int, int, int, int]] = []
    _split(rng, wall, door, rooms, 1, 1, rows - 1, cols - 1, min_room, extra_doors, depth=0)

    x = rng.uniform(0.0, 0.12, size=(rows, cols))
    for r0, c0, r1, c1 in rooms:
        _furnish(rng, x, r0, c0, r1, c1, clutter)
    x[wall] = rng.uniform(0.85, 1.0, size=int(wall.sum()))
    x[door] = rng.uniform(0.0, 0.15, size=int(door.sum()))
    # light blur: a mapper smears edges; walls stay above 0.5, free space stays low
    pad = np.pad(x, 1, mode="edge")
    mean = (
        sum(
            pad[1 + dr : rows + 1 + dr, 1 + dc : cols + 1 + dc]
            for dr in (-1, 0, 1)
            for dc in (-1, 0, 1)
        )
        / 9
    )
    x = 0.75 * x + 0.25 * mean
    x[wall & ~door] = np.maximum(x[wall & ~door], 0.8)
    return np.clip(x, 0.0, 1.0)


def _split(
    rng: np.random.Generator,
    wall: npt.NDArray[np.bool_],
    door: npt.NDArray[np.bool_],
    rooms: list[tuple[int, int, int, int]],
    r0: int,
    c0: int,
    r1: int,
    c1: int,
    min_room: int,
    extra: float,
    depth: int,
) -> None:
    """Split the free box [r0, r1) × [c0, c1) with a wall (or corridor) and a door; recurse."""
    h, w = r1 - r0, c1 - c0
    horizontal = h > w if abs(h - w) > 2 else bool(rng.random() < 0.5)
    span = h if horizontal else w
    corridor = depth < 2 and span >= 3 * min_room and rng.random() < 0.5
    need = 2 * min_room + (4 if corridor else 1)
    if span < need:
        rooms.append((r0, c0, r1, c1))
        return
    at = (
        int(rng.integers(r0 + min_room, r1 - min_room - (3 if corridor else 0)))
        if horizontal
        else int(rng.integers(c0 + min_room, c1 - min_room - (3 if corridor else 0)))
    )
    lines = [at, at + 3] if corridor else [at]
    for line in lines:
        if horizontal:
            wall[line, c0:c1] = True
            _doors(rng, door, [(line, c) for c in range(c0, c1)], extra)
        else:
            wall[r0:r1, line] = True
            _doors(rng, door, [(r, line) for r in range(r0, r1)], extra)
    first_end, second_start = lines[0], lines[-1] + 1
    if horizontal:
        _split(rng, wall, door, rooms, r0, c0, first_end, c1, min_room, extra, depth + 1)
        _split(rng, wall, door, rooms, second_start, c0, r1, c1, min_room, extra, depth + 1)
    else:
        _split(rng, wall, door, rooms, r0, c0, r1, first_end, min_room, extra, depth + 1)
        _split(rng, wall, door, rooms, r0, second_start, r1, c1, min_room, extra, depth + 1)


def _doors(
    rng: np.random.Generator,
    door: npt.NDArray[np.bool_],
    cells: list[tuple[int, int]],
    extra: float,
) -> None:
    """One door of width 1–2 in a wall, and a second one with probability ``extra``."""
    n = len(cells)
    for _ in range(1 + int(rng.random() < extra)):
        width = int(rng.integers(1, 3))
        at = int(rng.integers(1, max(2, n - width)))
        for r, c in cells[at : at + width]:
            door[r, c] = True


def _furnish(
    rng: np.random.Generator, x: FloatArray, r0: int, c0: int, r1: int, c1: int, clutter: float
) -> None:
    """Furniture and uncertain patches inside a room, kept off the room's edges (doors)."""
    area = (r1 - r0) * (c1 - c0)
    for _ in range(int(rng.poisson(clutter * area / 25))):
        h, w = int(rng.integers(1, 4)), int(rng.integers(1, 4))
        if r1 - r0 - h - 2 < 1 or c1 - c0 - w - 2 < 1:
            continue
        r = int(rng.integers(r0 + 1, r1 - h - 1))
        c = int(rng.integers(c0 + 1, c1 - w - 1))
        lo, hi = (0.7, 1.0) if rng.random() < 0.6 else (0.3, 0.6)
        x[r : r + h, c : c + w] = rng.uniform(lo, hi, size=(h, w))
