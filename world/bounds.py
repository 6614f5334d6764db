"""The checked range of every numeric scenario key, and why each bound sits where it does.

A scenario file is untrusted input (STYLE.md habit 3): every number in it is checked against a
named range here before anything uses it, so a bad value ends in one line naming the key, the
range and the fix, never in an allocation, an overflow or a loop that does not end. The table
is per key (``section.key`` as the error names it); :func:`check` is called by the scenario
reader for every key it takes, and :func:`check_generator_options` for the ``[map]`` options of
a generator, before the generator allocates anything.

Bounds that are not a matter of taste:

* **Seeds** are non-negative 64-bit integers: NumPy's ``SeedSequence`` refuses negative ones.
* **Map size.** A run's map has at most :data:`MAX_RUN_CELLS` = 2048² cells (a generator's
  ``size``, or a map file after its crop and resample), checked before the map is generated or
  resampled. Why 2048²: a run keeps a few dozen per-cell arrays (truth, costs, knowledge, the
  estimate, the planner's graph and distances); ``benchmarks/scale.py`` measured 383 MB peak at
  1024² (193 MB at 64²), about 190 B per cell, so 2048² needs about 1 GB and 4000² (a value the
  fuzzer tried) over 3 GB. Map *files* may be larger (up to :data:`world.maps.MAX_MAP_CELLS`)
  when ``map.size`` resamples them down.
* ``encoder.sigma`` is at most 10⁶ cells: the path weights square it (eq.
  ``path_weights_stand``), and beyond any map's diagonal a larger σ changes nothing; at least
  10⁻³ so that ``2σ²`` stays a normal float.
* ``planner.a`` must exceed the planner's tie tolerance times the largest cost-to-go of a
  feasible path, ``TIE_TOL · N · (ε + a)`` for a map of N cells
  (:func:`min_a`): the path is extracted by walking from the start to the neighbour whose
  ``cost + cost-to-go`` is within that tolerance of the best, which strictly approaches the goal
  only while every entered cell costs more than the tolerance (a free cell costs ``a``). The
  paper's 0.025 is far above it on every map size allowed (the bound is 2.0·10⁻⁶ at 64², 2.1·10⁻³
  at 2048²); ``a = 1e-12`` on a 21×21 maze made the walk circle until it gave up.
* ``supporter.t_max`` and the route's length are at most :data:`protocol.control.MAX_ROUTE`, what a
  Hello carries; windows at most :data:`protocol.codebook.MAX_WINDOW`, what a Sense carries.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

from protocol.codebook import MAX_WINDOW
from protocol.config import MAX_RUN_CELLS
from protocol.control import MAX_ROUTE
from protocol.grid import TIE_TOL
from protocol.quantize import MAX_VALUE_BITS, MIN_VALUE_BITS

from .errors import ScenarioError

MAX_RUN_SIDE = math.isqrt(MAX_RUN_CELLS)  # 2048: the Hello's bound (protocol.config)
MAX_SEED = (1 << 63) - 1
MAX_STEPS_LIMIT = 1_000_000
MAX_NAME = 200  # characters of a scenario's name (it is printed and recorded)
MAX_SCENARIO_BYTES = 1 << 20  # a scenario file is a few hundred bytes; a route is one per move


@dataclass(frozen=True, slots=True)
class Range:
    lo: float
    hi: float
    why: str
    open_lo: bool = False  # lo itself is excluded

    def holds(self, v: float) -> bool:
        return (self.lo < v if self.open_lo else self.lo <= v) and v <= self.hi

    def text(self) -> str:
        return f"{'(' if self.open_lo else '['}{_num(self.lo)}, {_num(self.hi)}]"


_SEED = Range(0, MAX_SEED, "a seed is a non-negative 64-bit integer (NumPy's SeedSequence)")
RANGES: dict[str, Range] = {
    "scenario.seed": _SEED,
    "scenario.max_steps": Range(1, MAX_STEPS_LIMIT, "a run is at least one step"),
    "map.seed": _SEED,
    "map.crop_margin": Range(0, MAX_RUN_SIDE * 16, "cells kept around the known area"),
    "seeker.window": Range(3, MAX_WINDOW, "odd, at least 3, at most what a Sense carries"),
    "supporter.window": Range(3, MAX_WINDOW, "odd, at least 3, at most what a Sense carries"),
    "supporter.t_max": Range(1, MAX_ROUTE, "the route's ticks, at most what a Hello carries"),
    "planner.a": Range(0, 1e6, "a move always costs time", True),
    "planner.epsilon": Range(0, 1, "a map value"),
    "encoder.sigma": Range(1e-3, 1e6, "cells (the path weights square it)"),
    "encoder.n_m": Range(MIN_VALUE_BITS, MAX_VALUE_BITS, "bits per quantized value"),
    "encoder.lambda0": Range(0, 1e6, "the bandwidth price per bit; 0 sends the best view"),
}

GENERATOR_OPTIONS: dict[str, dict[str, tuple[type, Range]]] = {
    "maze": {"loops": (float, Range(0, 1, "a share of the remaining walls"))},
    "realistic": {
        "min_room": (int, Range(4, MAX_RUN_SIDE, "cells of a room's side")),
        "extra_doors": (float, Range(0, 1, "a probability")),
        "clutter": (float, Range(0, 25, "pieces of furniture per 25 cells of floor")),
    },
}


def check(key: str, value: Any) -> None:
    """Raise a one-line :class:`ScenarioError` unless the number ``value`` of ``key`` (as
    ``section.key``, or ``seeker[1].window`` for a member of a team) is in its range; keys
    without a range pass."""
    r = RANGES.get(re.sub(r"\[\d+\]\.", ".", key))
    if r is None or isinstance(value, bool) or not isinstance(value, int | float):
        return
    if isinstance(value, float) and not math.isfinite(value):
        raise ScenarioError(f"{key} = {value} must be a finite number")
    if not r.holds(value):
        raise ScenarioError(f"{key} = {_short(value)} is outside {r.text()}: {r.why}; fix it")


def check_generator_options(generator: str, options: dict[str, Any]) -> None:
    """The ``[map]`` options of ``generator``: known names, numbers of the right kind, in range."""
    table = GENERATOR_OPTIONS.get(generator, {})
    for k, v in options.items():
        if k not in table:
            valid = ", ".join(table) or "none"
            raise ScenarioError(f"map.{k} is not an option of the {generator} generator ({valid})")
        kind, r = table[k]
        ok_kind = isinstance(v, int) if kind is int else isinstance(v, int | float)
        if isinstance(v, bool) or not ok_kind:
            what = "an integer" if kind is int else "a number"
            raise ScenarioError(f"map.{k} must be {what}, got {_short(v)}")
        if not (math.isfinite(v) and r.holds(v)):
            raise ScenarioError(f"map.{k} = {_short(v)} is outside {r.text()}: {r.why}; fix it")


def check_run_shape(where: str, rows: int, cols: int) -> None:
    """A run's map is at most :data:`MAX_RUN_CELLS` cells (module docstring: why)."""
    if rows < 1 or cols < 1:
        raise ScenarioError(f"{where}: a map of {rows}x{cols} cells has no cell; make it larger")
    if rows * cols > MAX_RUN_CELLS:
        raise ScenarioError(
            f"{where}: a {rows}x{cols} map is over the {MAX_RUN_SIDE}x{MAX_RUN_SIDE} cells a run "
            f"may use (about 190 B per cell: ~1 GB at the bound); give a smaller map.size"
        )


def min_a(cells: int, epsilon: float) -> float:
    """The least ``planner.a`` whose paths the planner extracts on a map of ``cells`` cells:
    ``a > TIE_TOL · max(1, N · (ε + a))`` (module docstring), i.e. ``a > t ε / (1 − t)`` with
    ``t = TIE_TOL · N``, and ``a > TIE_TOL``."""
    t = TIE_TOL * cells
    return math.inf if t >= 1 else max(t * epsilon / (1.0 - t), TIE_TOL)


def _num(x: float) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."
