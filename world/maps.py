"""Occupancy-grid maps: loaders, area-weighted down-sampling and a maze generator.

A map is a ``numpy.float64`` array of shape ``(rows, cols)`` with values in ``[0, 1]``
(1 = untraversable, 0 = free, 0.5 = unknown in trinary ROS maps), indexed ``(row, column)``
from the top-left. Every function is pure; invalid input raises :class:`world.errors.MapError`
with a message naming the file or value, the limit and the fix.

Decisions worth knowing:

* ROS YAML: a strict line parser (no PyYAML). Accepted: blank lines, ``#`` comments (full-line,
  or after whitespace), ``key: value`` lines for exactly ``image``, ``resolution``, ``origin``,
  ``negate``, ``occupied_thresh``, ``free_thresh``, ``mode``; values may be quoted. Unknown or
  duplicate keys, indentation and any other syntax are rejected. Only ``image`` is required;
  missing keys take the values ROS 1 map_saver writes (negate 0, occupied_thresh 0.65,
  free_thresh 0.196, mode trinary). ``resolution`` and ``origin`` are validated, not returned.
* PGM: the pixel count must match ``width * height`` exactly (extra bytes/values are an error,
  not ignored); P2 may carry ``#`` comments between pixel values too.
* ``raw`` mode returns ``v / maxval`` (ROS returns ``v`` itself); thresholds/negate are unused.
* Moving AI: ``W`` (water) is untraversable for a ground robot, like ``@``, ``O`` and ``T``;
  ``S`` (swamp) and ``G`` are passable. Trailing blank lines and CRLF line ends are accepted.
* Size bounds: at most :data:`MAX_MAP_CELLS` cells per map (checked from the header before the
  array is allocated) and at most :data:`MAX_FILE_BYTES` bytes per file read.
* :func:`resample` uses sparse weight matrices (each input cell overlaps at most two output
  cells), so memory stays linear in the map size; the output is clipped to ``[0, 1]`` to remove
  rounding noise. Its input must itself be finite and in ``[0, 1]``. An int ``size`` rounds the
  shorter side half-to-even (Python ``round``), never below 1.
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

Grid = npt.NDArray[np.float64]

MAX_MAP_CELLS = 16_000_000
"""Largest map (rows * cols) any loader or generator will allocate."""
MAX_FILE_BYTES = 8 * MAX_MAP_CELLS
"""Largest file read: room for a 16-bit P5 or an ASCII P2 image of MAX_MAP_CELLS pixels."""

_ROS_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode")
_MODES = ("trinary", "scale", "raw")
_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")
_SUFFIXES = (".yaml", ".yml", ".map", ".npy")


def _err(where: object, problem: str, fix: str) -> MapError:
    """Build a MapError reading ``"<where>: <problem>; <fix>"``."""
    return MapError(f"{where}: {problem}; {fix}")


def _require_file(path: Path) -> None:
    """Raise a MapError naming ``path`` unless it is an existing regular file."""
    if not path.is_file():
        raise _err(path, "map file not found", "check the path")


def _check_unit(where: object, grid: Grid, fix: str) -> None:
    """Raise unless every value of ``grid`` is finite and in [0, 1]."""
    if not (np.isfinite(grid).all() and grid.min() >= 0.0 and grid.max() <= 1.0):
        raise _err(where, "map values must be finite and in [0, 1]", fix)


def _read(path: Path, limit: int = MAX_FILE_BYTES) -> bytes:
    """Return the bytes of ``path`` after checking it exists and is at most ``limit`` bytes."""
    _require_file(path)
    size = path.stat().st_size
    if size > limit:
        raise _err(path, f"file is {size} bytes, over the limit of {limit}", "use a smaller map")
    return path.read_bytes()


def _check_cells(where: str, rows: int, cols: int) -> None:
    """Raise unless ``rows`` x ``cols`` is a non-empty map of at most MAX_MAP_CELLS cells."""
    if rows < 1 or cols < 1:
        raise MapError(f"{where}: map size must be at least 1x1, got {rows}x{cols}; fix the header")
    if rows * cols > MAX_MAP_CELLS:
        too_big = f"map of {rows}x{cols} cells exceeds MAX_MAP_CELLS = {MAX_MAP_CELLS}"
        raise _err(where, too_big, "downsample the map first")


def _number(where: str, key: str, text: str) -> float:
    """Parse a plain decimal number (no nan/inf/underscores) for YAML ``key``."""
    if not _NUMBER.fullmatch(text):
        raise MapError(f"{where}: '{key}' must be a number, got {text!r}; fix the YAML")
    return float(text)


def _parse_ros_yaml(where: str, text: str) -> dict[str, str]:
    """Split a ROS map YAML into ``{key: raw value}``, rejecting anything but known keys."""
    fields: dict[str, str] = {}
    for lineno, line in enumerate(text.splitlines(), start=1):
        body = re.sub(r"(^|\s)#.*$", "", line).rstrip()
        if not body:
            continue
        at, match = f"{where}: line {lineno}", re.fullmatch(r"([A-Za-z_]+):\s*(.*)", body)
        if match is None:
            raise _err(at, f"expected 'key: value', got {line!r}", "fix the YAML")
        key, value = match.groups()
        if key not in _ROS_KEYS:
            raise _err(at, f"unknown key {key!r}", f"use {', '.join(_ROS_KEYS)}")
        if key in fields:
            raise _err(at, f"duplicate key {key!r}", "keep one")
        if len(value) >= 2 and value[0] == value[-1] and value[0] in "'\"":
            value = value[1:-1]
        fields[key] = value
    return fields


def _parse_pgm(where: str, data: bytes) -> tuple[npt.NDArray[np.int64], int]:
    """Decode a P2 or P5 PGM into ``(pixels as int64 (rows, cols), maxval)``."""
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:
        while pos < len(data) and (data[pos : pos + 1].isspace() or data[pos] == ord("#")):
            if data[pos] == ord("#"):
                end = data.find(b"\n", pos)
                pos = len(data) if end < 0 else end
            pos += 1
        start = pos
        while pos < len(data) and not data[pos : pos + 1].isspace() and data[pos] != ord("#"):
            pos += 1
        if start == pos:
            raise _err(where, "PGM header is truncated", "need magic, width, height, maxval")
        tokens.append(data[start:pos])
    magic = tokens[0]
    if magic not in (b"P2", b"P5"):
        raise _err(where, f"unsupported image magic {magic[:8]!r}", "convert it to PGM P2/P5")
    if not all(t.isdigit() for t in tokens[1:]):
        raise _err(where, f"PGM width/height/maxval not integers: {tokens[1:]}", "fix the image")
    cols, rows, maxval = (int(t) for t in tokens[1:])
    _check_cells(where, rows, cols)
    if not 1 <= maxval <= 65535:
        raise MapError(f"{where}: PGM maxval must be in [1, 65535], got {maxval}; fix the image")
    count = rows * cols
    if magic == b"P5":
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        have, need = len(data) - pos - 1, count * dtype.itemsize
        if have != need or not data[pos : pos + 1].isspace():
            problem = "truncated" if have < need else "followed by extra bytes"
            if not data[pos : pos + 1].isspace():
                problem = "not preceded by a single whitespace byte"
            got = f"{max(have, 0)} bytes for {cols}x{rows} pixels, expected {need}"
            raise _err(where, f"P5 pixel data is {problem}: {got}", "re-export the image")
        flat = np.frombuffer(data, dtype=dtype, count=count, offset=pos + 1).astype(np.int64)
    else:
        body = re.sub(rb"#[^\n]*", b"", data[pos:]).split()
        if len(body) != count:
            problem = "truncated" if len(body) < count else "followed by extra values"
            got = f"{len(body)} values for {cols}x{rows} pixels, expected {count}"
            raise _err(where, f"P2 pixel data is {problem}: {got}", "re-export the image")
        if not all(t.isdigit() for t in body):
            raise MapError(f"{where}: P2 pixel values must be non-negative integers; fix the image")
        flat = np.array(body, dtype=np.int64)
    pixels = flat.reshape(rows, cols)
    if int(pixels.max()) > maxval:
        r, c = np.argwhere(pixels > maxval)[0]
        bad = f"pixel (row {r}, col {c}) is {pixels[r, c]}, above maxval {maxval}"
        raise _err(where, bad, "fix the image")
    return pixels, maxval


def load_ros_map(yaml_path: str | os.PathLike[str]) -> Grid:
    """Load a ROS map_server YAML and its PGM image into an occupancy grid (row 0 = image top).

    With ``p = (maxval - v) / maxval`` (or ``v / maxval`` if ``negate`` is 1): ``trinary`` gives
    1.0 where ``p > occupied_thresh``, 0.0 where ``p < free_thresh``, else 0.5; ``scale`` gives
    the same 1.0/0.0 and a linear ramp in between; ``raw`` gives ``v / maxval``.
    """
    path = Path(yaml_path)
    where = str(path)
    try:
        text = _read(path, limit=1 << 20).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MapError(f"{where}: not UTF-8 text ({exc}); a ROS map YAML is plain text") from exc
    fields = _parse_ros_yaml(where, text)
    if not fields.get("image"):
        raise MapError(f"{where}: required key 'image' is missing or empty; add 'image: map.pgm'")
    if "resolution" in fields:
        res = _number(where, "resolution", fields["resolution"])
        if not (math.isfinite(res) and res > 0):
            raise MapError(f"{where}: 'resolution' must be > 0, got {res}; fix the YAML")
    if "origin" in fields:
        match = re.fullmatch(r"\[(.*)\]", fields["origin"])
        parts = match.group(1).split(",") if match else []
        if len(parts) != 3:
            raise _err(where, f"'origin' must be [x, y, yaw], got {fields['origin']!r}", "fix it")
        for part in parts:
            if not math.isfinite(_number(where, "origin", part.strip())):
                raise MapError(f"{where}: 'origin' entries must be finite; fix the YAML")
    negate = fields.get("negate", "0")
    if negate not in ("0", "1"):
        raise MapError(f"{where}: 'negate' must be 0 or 1, got {negate!r}; fix the YAML")
    occ = _number(where, "occupied_thresh", fields.get("occupied_thresh", "0.65"))
    free = _number(where, "free_thresh", fields.get("free_thresh", "0.196"))
    for key, val in (("occupied_thresh", occ), ("free_thresh", free)):
        if not 0.0 <= val <= 1.0:
            raise MapError(f"{where}: '{key}' must be in [0, 1], got {val}; fix the YAML")
    if not free < occ:
        order = f"'free_thresh' ({free}) must be less than 'occupied_thresh' ({occ})"
        raise _err(where, order, "fix the YAML")
    mode = fields.get("mode", "trinary")
    if mode not in _MODES:
        raise _err(where, f"'mode' must be one of {', '.join(_MODES)}, got {mode!r}", "fix it")
    image = path.parent / fields["image"]
    pixels, maxval = _parse_pgm(str(image), _read(image))
    value = pixels.astype(np.float64) / maxval
    if mode == "raw":
        return value
    p = value if negate == "1" else (maxval - pixels).astype(np.float64) / maxval
    if mode == "scale":
        return np.clip((p - free) / (occ - free), 0.0, 1.0)
    grid = np.full(p.shape, 0.5, dtype=np.float64)
    grid[p > occ] = 1.0
    grid[p < free] = 0.0
    return grid


def load_movingai(path: str | os.PathLike[str]) -> Grid:
    """Load a Moving AI ``.map``: ``.``/``G``/``S`` become 0.0, ``@``/``O``/``T``/``W`` 1.0."""
    file = Path(path)
    where = str(file)
    lines = _read(file).decode("latin-1").replace("\r\n", "\n").split("\n")
    while lines and not lines[-1].strip():
        lines.pop()
    header = [line.split() for line in lines[:4]]
    patterns = (r"type \S+", r"height \d+", r"width \d+", r"map")
    for i, pattern in enumerate(patterns):
        if i >= len(header) or not re.fullmatch(pattern, " ".join(header[i])):
            got = repr(lines[i]) if i < len(lines) else "end of file"
            fix = "a Moving AI map starts with 'type T', 'height H', 'width W', 'map'"
            raise _err(f"{where}: line {i + 1}", f"expected {pattern!r}, got {got}", fix)
    rows, cols = int(header[1][1]), int(header[2][1])
    _check_cells(where, rows, cols)
    body = lines[4:]
    if len(body) != rows:
        rows_msg = f"header says height {rows} but the map has {len(body)} rows"
        raise _err(where, rows_msg, "fix the header or the rows")
    for r, line in enumerate(body):
        if len(line) != cols:
            width_msg = f"row has {len(line)} characters, header says width {cols}"
            raise _err(f"{where}: line {r + 5}", width_msg, "fix the row or the header")
    table = np.full(256, np.nan)
    table[[ord(c) for c in ".GS"]] = 0.0
    table[[ord(c) for c in "@OTW"]] = 1.0
    codes = np.frombuffer("".join(body).encode("latin-1"), dtype=np.uint8).reshape(rows, cols)
    grid = table[codes]
    if np.isnan(grid).any():
        r, c = np.argwhere(np.isnan(grid))[0]
        fix = "use '.', 'G', 'S' (free) or '@', 'O', 'T', 'W' (blocked)"
        raise _err(f"{where}: line {r + 5}, column {c + 1}", f"unknown terrain {body[r][c]!r}", fix)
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


def resample(grid: Grid, size: int | tuple[int, int]) -> Grid:
    """Down-sample by area-weighted averaging: each output cell is the mean of the input area
    it covers, fractional overlaps weighted. An int ``size`` sets the longer side (aspect kept,
    the other side rounded, at least 1); a tuple sets ``(rows, cols)``."""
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
        raise _err("resample", up, "pass a smaller size")
    rows_done = np.asarray(_weights(n_r, out_r) @ arr)
    out = np.asarray(_weights(n_c, out_c) @ rows_done.T).T
    return np.ascontiguousarray(np.clip(out, 0.0, 1.0))


def maze(seed: int, size: int = 30, loops: float = 0.1) -> Grid:
    """Deterministic ``size`` x ``size`` 0/1 maze with one-cell corridors and some loops.

    A depth-first-backtracker perfect maze on the odd-cell lattice (walls 1, border walls), then
    a fraction ``loops`` of the remaining walls between two corridor cells is removed. For an
    even ``size`` the last row and column are walls. All free cells are 4-connected.
    """
    if isinstance(size, bool) or not isinstance(size, int | np.integer) or size < 5:
        raise MapError(f"maze: size must be an integer >= 5, got {size!r}; pass a larger size")
    if size * size > MAX_MAP_CELLS:
        raise _err("maze", f"{size}x{size} exceeds MAX_MAP_CELLS", "pass a smaller size")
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


def load_map(path: str | os.PathLike[str]) -> Grid:
    """Load any supported map by suffix: ``.yaml``/``.yml`` (ROS), ``.map`` (Moving AI) or
    ``.npy`` (a 2-D array of finite values in [0, 1], returned as float64)."""
    file = Path(path)
    suffix = file.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return load_ros_map(file)
    if suffix == ".map":
        return load_movingai(file)
    if suffix != ".npy":
        raise _err(file, f"unsupported map suffix {suffix!r}", f"use {', '.join(_SUFFIXES)}")
    _require_file(file)
    try:
        raw = np.load(file, mmap_mode="r", allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise MapError(f"{file}: not a readable .npy array ({exc}); save it with np.save") from exc
    if raw.ndim != 2:
        raise _err(file, f".npy map must be 2-D, got shape {raw.shape}", "save (rows, cols)")
    _check_cells(str(file), *raw.shape)
    if raw.dtype.kind not in "biuf":
        raise MapError(f"{file}: .npy map must be numeric, got dtype {raw.dtype}; save floats")
    grid = np.array(raw, dtype=np.float64)
    _check_unit(file, grid, "clip the array before saving")
    return grid
