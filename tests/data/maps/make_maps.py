"""Writes the small map fixtures of this folder (run from the repository root; the files are
committed, this script documents how they were made).

- ``lab.pgm`` (P2, header and body comments, trailing blank lines) + ``lab.yaml`` (flow-style
  origin, an extra key): a 24x40 SLAM-like map, mostly unknown (205), with a mapped 10x20 room.
- ``lab_p5.pgm`` (P5, one trailing newline) + ``lab_p5.yaml``: the same pixels, binary.
- ``lab.png`` (RGBA; unknown pixels transparent, a 50% grey patch) + ``lab_scale.yaml``
  (block-style origin, ``mode: scale``).
- ``walls.map``: a 32x32 Moving AI maze of 7x7 rooms and one-cell walls (rows/cols 7, 15, 23,
  31), with whole wall segments removed as doors (a perfect maze over the 4x4 rooms).
- ``walls.map.scen``: four problems on ``walls.map``; ``arena.map.scen``: three problems on
  ``../shared/data/maps/movingai/arena.map`` (octile optimal lengths, no corner cutting).
"""

from __future__ import annotations

import heapq
import math
from pathlib import Path

import numpy as np
from PIL import Image

HERE = Path(__file__).parent


def lab_pixels() -> np.ndarray:
    px = np.full((24, 40), 205, dtype=np.uint8)
    px[6:16, 10:30] = 0
    px[7:15, 11:29] = 254
    px[10, 29] = 254  # a door in the east wall, into unknown space
    return px


def write_lab() -> None:
    px = lab_pixels()
    rows = "\n".join(" ".join(str(v) for v in row) for row in px[:12])
    rows2 = "\n".join(" ".join(str(v) for v in row) for row in px[12:])
    (HERE / "lab.pgm").write_text(
        f"P2\n# CREATOR: make_maps.py\n40 24\n255\n{rows}\n# half way\n{rows2}  \n\n\n"
    )
    (HERE / "lab.yaml").write_text(
        "image: lab.pgm\nresolution: 0.05\norigin: [-1.0, -0.6, 0.0]  # x, y, yaw\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nsaved_by: make_maps.py\n"
    )
    (HERE / "lab_p5.pgm").write_bytes(b"P5\n# binary\n40 24\n255\n" + px.tobytes() + b"\n")
    (HERE / "lab_p5.yaml").write_text(
        "image: lab_p5.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n"
    )
    rgba = np.zeros((24, 40, 4), dtype=np.uint8)
    rgba[..., :3] = px[..., None]
    rgba[..., 3] = np.where(px == 205, 0, 255)
    rgba[8:10, 12:14, :3] = 128  # occ = 127/255 = 0.498: the scale ramp
    Image.fromarray(rgba, "RGBA").save(HERE / "lab.png")
    (HERE / "lab_scale.yaml").write_text(
        "image: lab.png\nresolution: 0.05\norigin:\n  - -1.0\n  - -0.6\n  - 0.0\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\nmode: scale\n"
    )


def walls_grid() -> np.ndarray:
    grid = np.zeros((32, 32), dtype=np.uint8)
    for k in (7, 15, 23, 31):
        grid[k, :] = grid[:, k] = 1
    rng = np.random.default_rng(11)
    seen, stack = {(0, 0)}, [(0, 0)]
    while stack:
        r, c = stack[-1]
        nxt = [
            (r + dr, c + dc)
            for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= r + dr < 4 and 0 <= c + dc < 4 and (r + dr, c + dc) not in seen
        ]
        if not nxt:
            stack.pop()
            continue
        nr, nc = nxt[int(rng.integers(len(nxt)))]
        if nr != r:  # remove the horizontal wall segment between the two rooms
            grid[8 * max(r, nr) - 1, 8 * c : 8 * c + 7] = 0
        else:
            grid[8 * r : 8 * r + 7, 8 * max(c, nc) - 1] = 0
        seen.add((nr, nc))
        stack.append((nr, nc))
    return grid


def octile(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """Moving AI's optimal length: 8-connected, diagonal sqrt(2), no corner cutting."""
    dist = {start: 0.0}
    heap = [(0.0, start)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) == goal:
            return d
        if d > dist[(r, c)]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                nr, nc = r + dr, c + dc
                if (dr, dc) == (0, 0) or not (
                    0 <= nr < blocked.shape[0] and 0 <= nc < blocked.shape[1]
                ):
                    continue
                if blocked[nr, nc] or (dr and dc and (blocked[r, nc] or blocked[nr, c])):
                    continue
                nd = d + (math.sqrt(2) if dr and dc else 1.0)
                if nd < dist.get((nr, nc), math.inf):
                    dist[(nr, nc)] = nd
                    heapq.heappush(heap, (nd, (nr, nc)))
    raise ValueError(f"{goal} unreachable from {start}")


def write_scen(name: str, blocked: np.ndarray, pairs: list[tuple[int, int, int, int]]) -> None:
    h, w = blocked.shape
    lines = ["version 1"]
    for i, (sr, sc, gr, gc) in enumerate(pairs):
        opt = octile(blocked, (sr, sc), (gr, gc))
        lines.append(f"{i // 2}\t{name}\t{w}\t{h}\t{sc}\t{sr}\t{gc}\t{gr}\t{opt:.8f}")
    (HERE / f"{name}.scen").write_text("\n".join(lines) + "\n")


def main() -> None:
    write_lab()
    grid = walls_grid()
    rows = ["".join("@" if v else "." for v in row) for row in grid]
    (HERE / "walls.map").write_text(
        "type octile\nheight 32\nwidth 32\nmap\n" + "\n".join(rows) + "\n"
    )
    write_scen(
        "walls.map",
        grid.astype(bool),
        [(1, 1, 28, 28), (2, 26, 26, 2), (0, 0, 5, 5), (12, 3, 20, 29)],
    )
    root = Path(__file__).resolve().parents[3]
    shared = [p / "shared/data/maps" for p in (root.parent, root.parent.parent)]
    arena = next(p for p in shared if p.is_dir()) / "movingai" / "arena.map"
    lines = arena.read_text().splitlines()[4:]
    blocked = np.array([[ch not in ".GS" for ch in row] for row in lines])
    write_scen("arena.map", blocked, [(3, 3, 45, 45), (40, 5, 6, 42), (24, 2, 24, 46)])


if __name__ == "__main__":
    main()
