"""Turn a scenario's :class:`MapSpec` into the ground-truth array (generators, files, resampling).

A map file goes through four stages, in this order: read (:func:`world.maps.read_map`, unknown
cells NaN), crop (``map.crop``: ``"known"`` = the bounding box of the known cells grown by
``map.crop_margin``, or ``[r0, c0, r1, c1]`` end-exclusive, in the file's cells), the unknown
policy (``map.unknown``) and the resample (``map.size`` with ``map.resample``). A resample that
leaves at least :data:`DRIVABLE_WARN` of the cells drivable (at the paper's ε) while the
full-resolution map had clearly fewer logs a warning: walls thinner than a coarse cell have
averaged away.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from . import bounds, maps
from .errors import MapError, ScenarioError
from .reach import components
from .realistic import realistic

FloatArray = npt.NDArray[np.float64]
Cell = tuple[int, int]
GENERATORS = ("realistic", "maze")
_DEFAULT_SIZE = {"realistic": (64, 64), "maze": (30, 30)}
PAPER_EPSILON = 0.501
DRIVABLE_WARN = 0.95
"""Share of drivable coarse cells from which a resample is suspected of losing walls..."""
DRIVABLE_GAIN = 0.05
"""...when the full-resolution map had at least this much smaller a drivable share."""

log = logging.getLogger("commap.maps")


@dataclass(frozen=True, slots=True)
class LoadedMap:
    """A map as loaded: the truth, and where it came from in the file (for ``.scen`` cells)."""

    truth: FloatArray
    box: tuple[int, int, int, int]  # crop box in file cells, end-exclusive
    file_shape: tuple[int, int]  # the file's full size
    notes: tuple[str, ...] = ()  # warnings about the load (also logged once)

    def from_file(self, cell: Cell) -> Cell | None:
        """A file cell's coarse cell on the truth, or None if the crop cut it away."""
        r0, c0, r1, c1 = self.box
        if not (r0 <= cell[0] < r1 and c0 <= cell[1] < c1):
            return None
        rows, cols = self.truth.shape
        return ((cell[0] - r0) * rows // (r1 - r0), (cell[1] - c0) * cols // (c1 - c0))


_cache: dict[str, LoadedMap] = {}


def load(spec: object) -> LoadedMap:
    """The :class:`LoadedMap` a :class:`~world.scenario.MapSpec` describes (cached, read-only)."""
    key = repr(spec)
    if key not in _cache:
        loaded = _build(spec)
        loaded.truth.setflags(write=False)
        for note in loaded.notes:
            log.warning("%s", note)
        _cache[key] = loaded
    return _cache[key]


def build_map(spec: object) -> FloatArray:
    """The ground truth a :class:`~world.scenario.MapSpec` describes (cached, read-only)."""
    return load(spec).truth


_labels: dict[tuple[str, float], npt.NDArray[np.int32]] = {}


def feasible_components(spec: object, epsilon: float) -> npt.NDArray[np.int32]:
    """:func:`world.reach.components` of the map ``spec`` describes at ``epsilon`` (cached)."""
    key = (repr(spec), epsilon)
    if key not in _labels:
        _labels[key] = components(build_map(spec), epsilon)
    return _labels[key]


def map_shape(spec: object) -> tuple[int, int]:
    shape = build_map(spec).shape
    return (int(shape[0]), int(shape[1]))


def _whole(grid: FloatArray) -> tuple[int, int, int, int]:
    return (0, 0, int(grid.shape[0]), int(grid.shape[1]))


def _build(spec: object) -> LoadedMap:
    generator = getattr(spec, "generator", None)
    file = getattr(spec, "file", None)
    size = getattr(spec, "size", None)
    options = dict(getattr(spec, "options", {}))
    if (generator is None) == (file is None):
        raise ScenarioError("map: give exactly one of map.generator or map.file")
    if generator is not None:
        grid = _generate(str(generator), size, int(getattr(spec, "seed", 0)), options)
        return LoadedMap(grid, _whole(grid), (int(grid.shape[0]), int(grid.shape[1])))
    if options:
        raise MapError(f"map: options {sorted(options)} only apply to generators")
    path = Path(str(file))
    try:
        there = path.exists()
    except OSError as exn:  # a name too long for the file system, a loop of links
        raise ScenarioError(
            f"map.file {str(path)[:80]!r}: not a usable path ({exn.strerror}); check it"
        ) from None
    if not there:
        raise ScenarioError(
            f"map.file {str(path)!r} does not exist; check the path (relative to the scenario file)"
        )
    raw = maps.read_map(path)
    crop = getattr(spec, "crop", None)
    if crop is None:
        box = _whole(raw)
    elif crop == "known":
        box = maps.known_box(raw, int(getattr(spec, "crop_margin", 0)))
    elif isinstance(crop, tuple | list) and len(crop) == 4:
        box = (int(crop[0]), int(crop[1]), int(crop[2]), int(crop[3]))
    else:
        raise ScenarioError(f'map.crop = {crop!r}; use "known" or [r0, c0, r1, c1]')
    fine = maps.apply_unknown(maps.crop(raw, box), str(getattr(spec, "unknown", "prior")))
    grid = fine
    notes: tuple[str, ...] = ()
    if size is not None:
        target = size if isinstance(size, int) else (int(size[0]), int(size[1]))
        if isinstance(target, int):
            bounds.check_run_shape(f"{path}: map.size", target, 1)
        else:
            bounds.check_run_shape(f"{path}: map.size", *target)
        method = str(getattr(spec, "resample", "mean"))
        grid = maps.resample(fine, target, method)
        notes = _drivable_note(path, fine, grid, method)
    bounds.check_run_shape(f"{path} (after map.crop and map.size)", *grid.shape)
    shape = (int(raw.shape[0]), int(raw.shape[1]))
    return LoadedMap(np.asarray(grid, dtype=np.float64), box, shape, notes)


def _generate(generator: str, size: object, seed: int, options: dict[str, object]) -> FloatArray:
    if generator not in GENERATORS:
        raise ScenarioError(
            f"map.generator = {generator!r} is unknown; choose one of {', '.join(GENERATORS)}"
        )
    if size is None:
        shape = _DEFAULT_SIZE[generator]
    elif isinstance(size, int):
        shape = (size, size)
    else:
        shape = (int(size[0]), int(size[1]))  # type: ignore[index]
    # before anything is allocated: the size, and the options' names, kinds and ranges
    bounds.check_run_shape(f"map.size {list(shape)}", *shape)
    bounds.check_generator_options(generator, options)
    try:
        if generator == "realistic":
            return realistic(seed, shape, **options)  # type: ignore[arg-type]
        if shape[0] != shape[1]:
            raise ScenarioError(f"map.size {list(shape)}: the maze generator makes square mazes")
        return maps.maze(seed, shape[0], **options)  # type: ignore[arg-type]
    except TypeError as exn:
        raise ScenarioError(f"map: unknown option for generator {generator!r}: {exn}") from exn


def drivable_share(grid: FloatArray, epsilon: float = PAPER_EPSILON) -> float:
    """The share of cells with ``x <= epsilon`` (feasible, eq. ``cell_cost``)."""
    return float(np.mean(grid <= epsilon))


def _drivable_note(
    path: Path, fine: FloatArray, coarse: FloatArray, method: str
) -> tuple[str, ...]:
    before, after = drivable_share(fine), drivable_share(coarse)
    if after < DRIVABLE_WARN or after - before < DRIVABLE_GAIN:
        return ()
    fix = 'use resample = "max" or a larger size' if method == "mean" else "use a larger size"
    return (
        f"{path}: the {coarse.shape[0]}x{coarse.shape[1]} resample ({method}) leaves "
        f"{after:.0%} of the cells drivable, the {fine.shape[0]}x{fine.shape[1]} map {before:.0%}: "
        f"thin walls were lost; {fix}",
    )
