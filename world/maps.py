"""Occupancy-grid maps: loaders, area-weighted down-sampling and a maze generator.

A map is a ``numpy.float64`` array of shape ``(rows, cols)`` with values in ``[0, 1]``
(1 = untraversable, 0 = free, 0.5 = unknown in trinary ROS maps), indexed ``(row, column)``
from the top-left. Every function is pure; invalid input raises :class:`world.errors.MapError`
with a message naming the file or value, the limit and the fix.

Loading runs in four stages (:func:`world.mapsource.build_map` chains them):
:func:`read_map` (occupancy with ``NaN`` where the file says unknown), :func:`crop`,
:func:`apply_unknown` and :func:`resample`.

Decisions worth knowing:

* ROS map_server maps are read as map_server reads them: see :mod:`world.rosmap`.
* Unknown cells (map_server's -1) become :data:`PRIOR` = 0.5 by default: the value the Seeker's
  decoder assumes for a cell it has no information about (the QP's point closest to ``1/2``).
  With the paper's ε = 0.501 and a = 0.025 such a cell is drivable at cost 0.525, 21 times a
  free cell's 0.025: the robot may cross unmapped space but prefers mapped floor. ``free``
  makes it 0.0, ``occupied`` 1.0 (nothing unmapped is ever driven through).
* Moving AI: ``W`` (water) is untraversable for a ground robot, like ``@``, ``O`` and ``T``;
  ``S`` (swamp) and ``G`` are passable. Trailing blank lines and CRLF line ends are accepted.
* Size bounds: at most :data:`MAX_MAP_CELLS` cells per map (checked from the header before the
  array is allocated) and at most :data:`MAX_FILE_BYTES` bytes per file read.
* :func:`resample` ``mean`` uses sparse weight matrices (each input cell overlaps at most two
  output cells), so memory stays linear in the map size; the output is clipped to ``[0, 1]`` to
  remove rounding noise. ``max`` makes a coarse cell as occupied as the most occupied fine cell
  it overlaps (even partly), so a wall one fine cell thick survives any down-sampling; it may
  thicken walls and close a corridor narrower than a coarse cell. The input must be finite and
  in ``[0, 1]``. An int ``size`` sets the longer side and rounds the shorter side half-to-even
  (Python ``round``), never below 1.
* :func:`maze`: lattice cells sit at odd (row, col); the start cell is random; the number of
  walls removed for loops is ``round(loops * candidates)``, where candidates are the walls
  still standing between two lattice cells after the perfect maze is carved.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from world.errors import MapError
from world.mapfiles import (
    MAX_MAP_CELLS,
    check_cells,
    map_error,
    read_bytes,
    require_file,
)

Grid = npt.NDArray[np.float64]

_SUFFIXES = (".yaml", ".yml", ".map", ".npy")
UNKNOWN_POLICIES = ("prior", "free", "occupied")
PRIOR = 0.5
"""The value the Seeker's decoder assumes for a cell it knows nothing about (eq. ``decod_paper``)."""
RESAMPLE_METHODS = ("mean", "max")


def _check_unit(where: object, grid: Grid, fix: str) -> None:
    """Raise unless every value of ``grid`` is finite and in [0, 1]."""
    if not (np.isfinite(grid).all() and grid.min() >= 0.0 and grid.max() <= 1.0):
        raise map_error(where, "map values must be finite and in [0, 1]", fix)


def load_movingai(path: str | os.PathLike[str]) -> Grid:
    """Load a Moving AI ``.map``: ``.``/``G``/``S`` become 0.0, ``@``/``O``/``T``/``W`` 1.0."""
    file = Path(path)
    where = str(file)
    lines = read_bytes(file).decode("latin-1").replace("\r\n", "\n").split("\n")
    while lines and not lines[-1].strip():
        lines.pop()
    header = [line.split() for line in lines[:4]]
    patterns = (r"type \S+", r"height \d+", r"width \d+", r"map")
    for i, pattern in enumerate(patterns):
        if i >= len(header) or not re.fullmatch(pattern, " ".join(header[i])):
            got = repr(lines[i]) if i < len(lines) else "end of file"
            fix = "a Moving AI map starts with 'type T', 'height H', 'width W', 'map'"
            raise map_error(f"{where}: line {i + 1}", f"expected {pattern!r}, got {got}", fix)
    rows, cols = int(header[1][1]), int(header[2][1])
    check_cells(where, rows, cols)
    body = lines[4:]
    if len(body) != rows:
        rows_msg = f"header says height {rows} but the map has {len(body)} rows"
        raise map_error(where, rows_msg, "fix the header or the rows")
    for r, line in enumerate(body):
        if len(line) != cols:
            width_msg = f"row has {len(line)} characters, header says width {cols}"
            raise map_error(f"{where}: line {r + 5}", width_msg, "fix the row or the header")
    table = np.full(256, np.nan)
    table[[ord(c) for c in ".GS"]] = 0.0
    table[[ord(c) for c in "@OTW"]] = 1.0
    codes = np.frombuffer("".join(body).encode("latin-1"), dtype=np.uint8).reshape(rows, cols)
    grid = table[codes]
    if np.isnan(grid).any():
        r, c = np.argwhere(np.isnan(grid))[0]
        fix = "use '.', 'G', 'S' (free) or '@', 'O', 'T', 'W' (blocked)"
        raise map_error(
            f"{where}: line {r + 5}, column {c + 1}", f"unknown terrain {body[r][c]!r}", fix
        )
    return grid


def _weights(n_in: int, n_out: int) -> sp.csr_array:
    """Sparse (n_out, n_in) area-overlap matrix whose rows sum to 1 (requires n_out <= n_in).

    In units where an input cell is ``n_out`` long and an output cell ``n_in`` long, input cell
    ``j`` spans ``[j*n_out, (j+1)*n_out]`` and overlaps at most output cells ``i0`` and ``i0+1``.
    """
    j = np.arange(n_in, dtype=np.int64)
    i0 = (j * n_out) // n_in
    w0 = np.minimum((j + 1) * n_out, (i0 + 1) * n_in) - j * n_out
    i1 = np.minimum(i0 + 1, n_out - 1)
    rows = np.concatenate([i0, i1])
    data = np.concatenate([w0, n_out - w0]).astype(np.float64) / n_in
    return sp.csr_array((data, (rows, np.concatenate([j, j]))), shape=(n_out, n_in))


def resample(grid: Grid, size: int | tuple[int, int], method: str = "mean") -> Grid:
    """Down-sample: ``mean`` makes each output cell the area-weighted mean of the input area it
    covers (fractional overlaps weighted); ``max`` the largest value of any input cell it
    overlaps. An int ``size`` sets the longer side (aspect kept, the other side rounded, at
    least 1); a tuple sets ``(rows, cols)``."""
    if method not in RESAMPLE_METHODS:
        raise map_error(
            "resample", f"method {method!r} is unknown", f"use {' or '.join(RESAMPLE_METHODS)}"
        )
    arr = np.asarray(grid, dtype=np.float64)
    if arr.ndim != 2 or arr.size == 0:
        raise MapError(f"resample: grid must be a non-empty 2-D array, got shape {arr.shape}")
    _check_unit("resample", arr, "clip the map first")
    n_r, n_c = arr.shape
    if isinstance(size, tuple):
        out_r, out_c = (int(s) for s in size)
    else:
        longer = max(n_r, n_c)
        ratio = int(size) / longer
        out_r = int(size) if n_r == longer else max(1, round(n_r * ratio))
        out_c = int(size) if n_c == longer else max(1, round(n_c * ratio))
    if out_r < 1 or out_c < 1:
        raise MapError(f"resample: size must be >= 1, got {size}; pass a positive size")
    if out_r > n_r or out_c > n_c:
        up = f"size {out_r}x{out_c} is larger than the map {n_r}x{n_c} (no up-sampling)"
        raise map_error("resample", up, "pass a smaller size")
    if method == "max":
        return _max_pool(_max_pool(arr, out_r).T, out_c).T.copy()
    rows_done = np.asarray(_weights(n_r, out_r) @ arr)
    out = np.asarray(_weights(n_c, out_c) @ rows_done.T).T
    return np.ascontiguousarray(np.clip(out, 0.0, 1.0))


def _max_pool(arr: Grid, n_out: int) -> Grid:
    """Max over axis 0 of every input row that output row ``i`` overlaps: rows
    ``floor(i n / n_out)`` to ``ceil((i + 1) n / n_out) - 1``."""
    n_in = arr.shape[0]
    out = np.empty((n_out, arr.shape[1]))
    for i in range(n_out):
        lo, hi = (i * n_in) // n_out, -((-(i + 1) * n_in) // n_out)
        out[i] = arr[lo:hi].max(axis=0)
    return out


def maze(seed: int, size: int = 30, loops: float = 0.1) -> Grid:
    """Deterministic ``size`` x ``size`` 0/1 maze with one-cell corridors and some loops.

    A depth-first-backtracker perfect maze on the odd-cell lattice (walls 1, border walls), then
    a fraction ``loops`` of the remaining walls between two corridor cells is removed. For an
    even ``size`` the last row and column are walls. All free cells are 4-connected.
    """
    if isinstance(size, bool) or not isinstance(size, int | np.integer) or size < 5:
        raise MapError(f"maze: size must be an integer >= 5, got {size!r}; pass a larger size")
    if size * size > MAX_MAP_CELLS:
        raise map_error("maze", f"{size}x{size} exceeds MAX_MAP_CELLS", "pass a smaller size")
    if not (math.isfinite(loops) and 0.0 <= loops <= 1.0):
        raise MapError(f"maze: loops must be in [0, 1], got {loops}; pass a fraction")
    rng = np.random.default_rng(seed)
    m = (size - 1) // 2
    grid = np.ones((size, size), dtype=np.float64)
    steps = ((-1, 0), (1, 0), (0, -1), (0, 1))
    stack = [(2 * int(rng.integers(m)) + 1, 2 * int(rng.integers(m)) + 1)]
    grid[stack[0]] = 0.0  # grid coordinates of lattice cells; free = visited
    while stack:
        r, c = stack[-1]
        options = [
            (r + 2 * dr, c + 2 * dc)
            for dr, dc in steps
            if 0 < r + 2 * dr < 2 * m and 0 < c + 2 * dc < 2 * m and grid[r + 2 * dr, c + 2 * dc]
        ]
        if not options:
            stack.pop()
            continue
        nr, nc = options[int(rng.integers(len(options)))]
        grid[nr, nc] = grid[(r + nr) // 2, (c + nc) // 2] = 0.0
        stack.append((nr, nc))
    # Walls between two lattice cells: r + c odd, strictly inside the lattice block.
    rr, cc = np.indices(grid.shape)
    inside = (rr >= 1) & (rr < 2 * m) & (cc >= 1) & (cc < 2 * m)
    walls = np.argwhere(inside & ((rr + cc) % 2 == 1) & (grid == 1.0))
    pick = rng.choice(len(walls), size=round(loops * len(walls)), replace=False)
    grid[walls[pick, 0], walls[pick, 1]] = 0.0
    return grid


def load_ros_map(yaml_path: str | os.PathLike[str], unknown: str = "prior") -> Grid:
    """A ROS map_server map (:mod:`world.rosmap`) with its unknown cells set by ``unknown``."""
    from world.rosmap import read_ros_map

    return apply_unknown(read_ros_map(yaml_path), unknown)


def read_map(path: str | os.PathLike[str]) -> Grid:
    """Any supported map by suffix, ``NaN`` where the file marks a cell unknown: ``.yaml``/``.yml``
    (ROS map_server), ``.map`` (Moving AI, no unknown cells) or ``.npy`` (a 2-D array of values
    in [0, 1], NaN allowed for unknown)."""
    from world.rosmap import read_ros_map

    file = Path(path)
    suffix = file.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return read_ros_map(file)
    if suffix == ".map":
        return load_movingai(file)
    if suffix != ".npy":
        raise map_error(file, f"unsupported map suffix {suffix!r}", f"use {', '.join(_SUFFIXES)}")
    require_file(file)
    try:
        raw = np.load(file, mmap_mode="r", allow_pickle=False)
    except (ValueError, OSError, EOFError) as exn:
        raise MapError(f"{file}: not a readable .npy array ({exn}); save it with np.save") from exn
    if raw.ndim != 2:
        raise map_error(file, f".npy map must be 2-D, got shape {raw.shape}", "save (rows, cols)")
    check_cells(str(file), *raw.shape)
    if raw.dtype.kind not in "biuf":
        raise MapError(f"{file}: .npy map must be numeric, got dtype {raw.dtype}; save floats")
    grid = np.array(raw, dtype=np.float64)
    known = grid[~np.isnan(grid)]
    if not (
        np.isfinite(known).all() and (known.size == 0 or (known.min() >= 0 and known.max() <= 1))
    ):
        raise map_error(
            file, "map values must be finite and in [0, 1] (NaN = unknown)", "clip the array"
        )
    return grid


def load_map(path: str | os.PathLike[str], unknown: str = "prior") -> Grid:
    """:func:`read_map` with the unknown cells set by ``unknown`` (:func:`apply_unknown`)."""
    return apply_unknown(read_map(path), unknown)


def apply_unknown(grid: Grid, unknown: str) -> Grid:
    """Replace unknown (NaN) cells: ``prior`` -> :data:`PRIOR`, ``free`` -> 0.0, ``occupied`` -> 1.0."""
    value = {"prior": PRIOR, "free": 0.0, "occupied": 1.0}.get(unknown)
    if value is None:
        raise map_error(
            "map.unknown", f"{unknown!r} is not a policy", f"use {', '.join(UNKNOWN_POLICIES)}"
        )
    return np.where(np.isnan(grid), value, grid)


def known_box(grid: Grid, margin: int = 0) -> tuple[int, int, int, int]:
    """``(r0, c0, r1, c1)`` (end-exclusive) of the cells that are not unknown, grown by ``margin``
    cells on every side and clipped to the map; the whole map if it has no unknown cells."""
    known = ~np.isnan(grid)
    if not known.any():
        raise MapError("map.crop = 'known': every cell of the map is unknown; crop it by hand")
    rows, cols = np.flatnonzero(known.any(axis=1)), np.flatnonzero(known.any(axis=0))
    n_r, n_c = grid.shape
    return (
        max(0, int(rows[0]) - margin),
        max(0, int(cols[0]) - margin),
        min(n_r, int(rows[-1]) + 1 + margin),
        min(n_c, int(cols[-1]) + 1 + margin),
    )


def crop(grid: Grid, box: tuple[int, int, int, int]) -> Grid:
    """The cells ``[r0:r1, c0:c1]`` of ``grid`` (end-exclusive), after checking the box."""
    r0, c0, r1, c1 = box
    n_r, n_c = grid.shape
    if not (0 <= r0 < r1 <= n_r and 0 <= c0 < c1 <= n_c):
        raise MapError(
            f"map.crop {list(box)} is not inside the {n_r}x{n_c} map; give [r0, c0, r1, c1] "
            f"with 0 <= r0 < r1 <= {n_r} and 0 <= c0 < c1 <= {n_c} (r1, c1 excluded)"
        )
    return np.ascontiguousarray(grid[r0:r1, c0:c1])
