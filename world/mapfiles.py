"""The guards every map reader applies before it parses: the file exists, is not too large,
and announces a map no larger than the project's bound (shared by :mod:`world.maps`,
:mod:`world.rosmap` and :mod:`world.movingai_scen`, so none of them imports another for them)."""

from __future__ import annotations

from pathlib import Path

from world.errors import MapError

MAX_MAP_CELLS = 16_000_000
"""Largest map (rows * cols) any loader or generator will allocate."""
MAX_FILE_BYTES = 8 * MAX_MAP_CELLS
"""Largest file read: room for a 16-bit P5 or an ASCII P2 image of MAX_MAP_CELLS pixels."""


def map_error(where: object, problem: str, fix: str) -> MapError:
    """Build a MapError reading ``"<where>: <problem>; <fix>"``."""
    return MapError(f"{where}: {problem}; {fix}")


def require_file(path: Path) -> None:
    """Raise a MapError naming ``path`` unless it is an existing regular file."""
    try:
        found = path.is_file()
    except OSError as exn:  # a name too long for the file system, a loop of links
        raise map_error(_cut(path), f"not a usable path ({exn.strerror})", "check it") from None
    if not found:
        raise map_error(path, "map file not found", "check the path")


def _cut(path: Path, limit: int = 80) -> str:
    text = str(path)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def read_bytes(path: Path, limit: int = MAX_FILE_BYTES) -> bytes:
    """Return the bytes of ``path`` after checking it exists and is at most ``limit`` bytes."""
    require_file(path)
    size = path.stat().st_size
    if size > limit:
        raise map_error(
            path, f"file is {size} bytes, over the limit of {limit}", "use a smaller map"
        )
    return path.read_bytes()


def check_cells(where: str, rows: int, cols: int) -> None:
    """Raise unless ``rows`` x ``cols`` is a non-empty map of at most MAX_MAP_CELLS cells."""
    if rows < 1 or cols < 1:
        raise MapError(f"{where}: map size must be at least 1x1, got {rows}x{cols}; fix the header")
    if rows * cols > MAX_MAP_CELLS:
        too_big = f"map of {rows}x{cols} cells exceeds MAX_MAP_CELLS = {MAX_MAP_CELLS}"
        raise map_error(where, too_big, "downsample the map first")
