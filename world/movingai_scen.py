"""Moving AI benchmark scenarios (``.map.scen``): start/goal pairs for a Moving AI map.

Format (version 1): a first line ``version 1``, then one problem per line, nine fields separated
by whitespace: bucket, map file, map width, map height, start x, start y, goal x, goal y, optimal
length. ``x`` is the column and ``y`` the row, from the top-left (0, 0). Blank lines are ignored;
a file over :data:`MAX_SCEN_BYTES` or :data:`MAX_PROBLEMS` problems is refused.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from .errors import MapError
from .mapsource import LoadedMap, feasible_components, load

Cell = tuple[int, int]
MAX_SCEN_BYTES = 64 << 20
MAX_PROBLEMS = 1_000_000


@dataclass(frozen=True, slots=True)
class Problem:
    """One line of a ``.scen``: start and goal as (row, column) of the full-resolution map."""

    bucket: int
    map: str
    width: int
    height: int
    start: Cell
    goal: Cell
    optimal: float


def read_scen(path: str | os.PathLike[str]) -> list[Problem]:
    """The problems of a Moving AI ``.scen`` file, in file order."""
    from .mapfiles import read_bytes

    file = Path(path)
    text = read_bytes(file, MAX_SCEN_BYTES).decode("latin-1").replace("\r\n", "\n")
    lines = text.split("\n")
    if not re.fullmatch(r"version\s+1(\.0)?\s*", lines[0]):
        raise MapError(f"{file}: line 1 must be 'version 1', got {lines[0][:40]!r}; not a .scen")
    out: list[Problem] = []
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        f = line.split()
        at = f"{file}: line {lineno}"
        if len(f) != 9:
            raise MapError(
                f"{at}: expected 9 fields (bucket, map, width, height, start x, start y, "
                f"goal x, goal y, optimal length), got {len(f)}; fix the line"
            )
        try:
            bucket, w, h, sx, sy, gx, gy = (int(f[i]) for i in (0, 2, 3, 4, 5, 6, 7))
            optimal = float(f[8])
        except ValueError:
            raise MapError(f"{at}: fields 1, 3-8 must be integers and 9 a number; fix it") from None
        if not (0 <= sx < w and 0 <= gx < w and 0 <= sy < h and 0 <= gy < h):
            raise MapError(f"{at}: start ({sx}, {sy}) or goal ({gx}, {gy}) is outside {w}x{h}")
        if not math.isfinite(optimal):
            raise MapError(f"{at}: optimal length {f[8]!r} is not finite; fix it")
        out.append(Problem(bucket, f[1], w, h, (sy, sx), (gy, gx), optimal))
        if len(out) > MAX_PROBLEMS:
            raise MapError(f"{file}: more than MAX_PROBLEMS = {MAX_PROBLEMS} problems; split it")
    if not out:
        raise MapError(f"{file}: no problems after the version line; add some")
    return out


@dataclass(frozen=True, slots=True)
class Pair:
    """A usable problem on the resampled grid: its start and goal, and its .scen line index."""

    start: Cell
    goal: Cell
    index: int  # 0-based, among the file's problems


def usable_pairs(
    problems: list[Problem], loaded: LoadedMap, labels: npt.NDArray[np.int32], where: str
) -> list[Pair]:
    """The problems scaled to the resampled grid (a file cell -> the coarse cell that covers
    it), keeping those whose start and goal survive the crop, differ, and are connected through
    feasible cells of the true map. A .scen made for another map size is refused."""
    out = []
    for i, p in enumerate(problems):
        if (p.height, p.width) != loaded.file_shape:
            h, w = loaded.file_shape
            raise MapError(
                f"{where}: problem {i + 1} is for a {p.width}x{p.height} map (width x height) but "
                f"the map file is {w}x{h}; use the .scen made for this map"
            )
        start, goal = loaded.from_file(p.start), loaded.from_file(p.goal)
        if start is None or goal is None or start == goal:
            continue
        if labels[start] and labels[start] == labels[goal]:
            out.append(Pair(start, goal, i))
    return out


_pairs: dict[tuple[str, float], list[Pair]] = {}


def scen_pairs(spec: object, epsilon: float) -> list[Pair]:
    """The usable start/goal pairs of ``spec``'s Moving AI ``.scen`` on its resampled grid
    (:func:`usable_pairs`; cached)."""
    key = (repr(spec), epsilon)
    if key not in _pairs:
        file = str(getattr(spec, "scen", None))
        problems = read_scen(file)
        _pairs[key] = usable_pairs(problems, load(spec), feasible_components(spec, epsilon), file)
    return _pairs[key]
