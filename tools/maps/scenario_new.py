"""``commap scenario new MAP_FILE --size 64 --out my.toml``: an annotated scenario for a map file.

How it chooses (on the map as loaded, at the paper's ε):

- the Seeker's start and goal are the two ends of a longest shortest path of the largest
  feasible component, on its mapped floor (below the unknown prior 0.5) where it has any
  (double sweep: the cell farthest from the component's first cell, then the cell farthest
  from that one), so they are far apart and mutually reachable;
- the Supporter flies straight across the whole map through the middle cell of the Seeker's
  optimal path, perpendicular to the start-goal direction, so its route crosses the Seeker's way;
  ``t_max`` is the route's length;
- the paper's realistic parameters otherwise (a, ε, σ, n_m, λ₀, windows 5 and 7), and
  ``vary = "seeker_endpoints"`` (or ``"scen"`` with the map's ``.scen`` beside it) so
  ``commap experiment`` draws reachable start/goal pairs.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from seeker.planner import cell_cost, cost_to_go, plan
from world.errors import ScenarioError
from world.maps import PRIOR
from world.mapsource import PAPER_EPSILON, load
from world.reach import components
from world.scenario import MapSpec

from ..cliutil import check_output

Cell = tuple[int, int]
A = 0.025
MIN_SIDE = 7  # the default codebook's Supporter window


def _farthest(cost: np.ndarray, mask: np.ndarray, source: Cell) -> Cell:
    dist = cost_to_go(cost, source)
    dist = np.where(mask, dist, -1.0)
    r, c = np.unravel_index(int(np.argmax(dist)), dist.shape)
    return (int(r), int(c))


def choose(truth: np.ndarray) -> tuple[Cell, Cell, Cell, str]:
    """``(start, goal, supporter start, route moves)`` for ``truth`` (see the module doc)."""
    rows, cols = truth.shape
    if min(rows, cols) < MIN_SIDE:
        raise ScenarioError(
            f"the map is {rows}x{cols}; a scenario needs at least {MIN_SIDE} cells a side"
        )
    labels = components(truth, PAPER_EPSILON)
    if labels.max() == 0:
        raise ScenarioError("the map has no feasible cell; check map.unknown and the thresholds")
    biggest = int(np.argmax(np.bincount(labels.ravel())[1:])) + 1
    mask = labels == biggest
    mapped = mask & (truth < PRIOR)  # mapped floor, if the component has any: not unknown space
    if mapped.any():
        mask = mapped
    cost = cell_cost(truth, A, PAPER_EPSILON)
    seed = tuple(int(v) for v in np.argwhere(mask)[0])
    start = _farthest(cost, mask, (seed[0], seed[1]))
    goal = _farthest(cost, mask, start)
    if start == goal:
        raise ScenarioError("the largest feasible area is a single cell; use a larger size")
    way = plan(cost, start, goal).path
    mid = way[len(way) // 2]
    if abs(goal[0] - start[0]) >= abs(goal[1] - start[1]):  # the Seeker goes north-south
        return start, goal, (mid[0], 0), "R" * (cols - 1)
    return start, goal, (0, mid[1]), "D" * (rows - 1)


TEMPLATE = """\
# Made by `commap scenario new {map_arg}` (tools/maps/scenario_new.py); edit freely.
# Coordinates are [row, column] from the top-left cell [0, 0]; `commap map` draws them.
name = "{name}"
seed = 0
max_steps = {max_steps}
vary = "{vary}"   # experiments: {vary_doc}

[map]
file = "{file}"   # absolute, or relative to this file
size = {size}        # the longer side (an int) or [rows, columns]
resample = "{resample}"  # mean | max (max keeps walls thinner than a coarse cell)
unknown = "{unknown}"    # unknown cells: prior (0.5, the Seeker's own prior) | free | occupied
{crop}{scen}
[seeker]
start = [{s0}, {s1}]   # the two ends of a longest shortest path: far apart, connected
goal = [{g0}, {g1}]
window = 5

[supporter]
start = [{b0}, {b1}]   # its straight flight crosses the Seeker's optimal path half way
route = "{route}"
t_max = {t_max}
window = 7

[planner]
a = 0.025
epsilon = 0.501

[encoder]
sigma = 10.0
n_m = 12
codebook = "default"
lambda0 = 0.004
"""


def scenario_text(
    map_file: Path,
    out: Path,
    size: int,
    resample: str,
    unknown: str,
    crop: str | None,
    map_arg: str,
) -> str:
    """The TOML of a new scenario for ``map_file`` to be written at ``out``."""
    spec = MapSpec(file=str(map_file), size=size, resample=resample, unknown=unknown, crop=crop)
    truth = np.asarray(load(spec).truth)
    start, goal, b0, route = choose(truth)
    scen_file = Path(str(map_file) + ".scen")

    def rel(p: Path) -> str:  # relative to the scenario unless that climbs far out
        r = os.path.relpath(p.resolve(), out.resolve().parent)
        return str(p.resolve()) if r.startswith(os.path.join("..", "..")) else r

    has_scen = scen_file.is_file()
    return TEMPLATE.format(
        map_arg=map_arg,
        name=out.stem,
        max_steps=max(1000, truth.size // 4),
        vary="scen" if has_scen else "seeker_endpoints",
        vary_doc="the .scen's start/goal pairs"
        if has_scen
        else "random reachable start/goal pairs",
        file=rel(map_file),
        size=size,
        resample=resample,
        unknown=unknown,
        crop=f'crop = "{crop}"   # the bounding box of the known cells\n' if crop else "",
        scen=f'scen = "{rel(scen_file)}"\n' if has_scen else "",
        s0=start[0],
        s1=start[1],
        g0=goal[0],
        g1=goal[1],
        b0=b0[0],
        b1=b0[1],
        route=route,
        t_max=len(route) + 1,
    )


def cmd_scenario_new(args: argparse.Namespace) -> int:
    out = Path(args.out)
    check_output(out, args.force)  # a usage error (64), before the map is read
    if not Path(args.map_file).is_file():
        raise ScenarioError(f"map file {args.map_file!r} does not exist; check the path")
    text = scenario_text(
        Path(args.map_file),
        out,
        args.size,
        args.resample,
        args.unknown,
        args.crop,
        " ".join([args.map_file, "--size", str(args.size)]),
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"scenario: {out} (check it with: commap map {out} --out {out.with_suffix('.png')})")
    return 0
