"""Turn a scenario's :class:`MapSpec` into the ground-truth array (generators, files, resampling)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from . import maps
from .errors import MapError, ScenarioError
from .realistic import realistic

FloatArray = npt.NDArray[np.float64]
GENERATORS = ("realistic", "maze")
_DEFAULT_SIZE = {"realistic": (64, 64), "maze": (30, 30)}
_cache: dict[str, FloatArray] = {}


def build_map(spec: object) -> FloatArray:
    """The ground truth a :class:`~world.scenario.MapSpec` describes (cached, read-only)."""
    key = repr(spec)
    if key not in _cache:
        grid = _build(spec)
        grid.setflags(write=False)
        _cache[key] = grid
    return _cache[key]


def map_shape(spec: object) -> tuple[int, int]:
    shape = build_map(spec).shape
    return (int(shape[0]), int(shape[1]))


def _build(spec: object) -> FloatArray:
    generator = getattr(spec, "generator", None)
    file = getattr(spec, "file", None)
    size = getattr(spec, "size", None)
    options = dict(getattr(spec, "options", {}))
    if (generator is None) == (file is None):
        raise ScenarioError("map: give exactly one of map.generator or map.file")
    if generator is not None:
        if generator not in GENERATORS:
            raise ScenarioError(
                f"map.generator = {generator!r} is unknown; choose one of {', '.join(GENERATORS)}"
            )
        shape = tuple(size) if size is not None else _DEFAULT_SIZE[generator]
        try:
            if generator == "realistic":
                return realistic(
                    int(getattr(spec, "seed", 0)), (int(shape[0]), int(shape[1])), **options
                )
            if shape[0] != shape[1]:
                raise ScenarioError(
                    f"map.size {list(shape)}: the maze generator makes square mazes"
                )
            return maps.maze(int(getattr(spec, "seed", 0)), int(shape[0]), **options)
        except TypeError as exn:
            raise ScenarioError(f"map: unknown option for generator {generator!r}: {exn}") from exn
    path = Path(str(file))
    if not path.exists():
        raise ScenarioError(
            f"map.file {str(path)!r} does not exist; check the path (relative to the scenario file)"
        )
    grid = maps.load_map(path)
    if size is not None:
        grid = maps.resample(grid, (int(size[0]), int(size[1])))
    if options:
        raise MapError(f"map: options {sorted(options)} only apply to generators")
    return np.asarray(grid, dtype=np.float64)
