"""``commap map SCENARIO --out map.png [--ascii]``: the map exactly as a run loads it (after crop,
unknown policy and resample), with the Seeker's start, goal and window and the Supporter's route
and window, so a start and a goal can be picked before a run.

Colours: white free (0), black infeasible (above ε), greys in between (0.5 = unknown space with
the ``prior`` policy). In the terminal: ``#`` infeasible, ``.`` free, ``:`` drivable but not
free (e.g. unknown space at 0.5), ``S`` start, ``G`` goal, ``B`` the Supporter's start, ``o`` its
route; columns are numbered across the top (tens over units), rows down the left.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import numpy.typing as npt

from tools.cliutil import check_output
from world.episode import run_config
from world.errors import ScenarioError
from world.mapsource import drivable_share, load
from world.scenario import Scenario, load_scenario

FloatArray = npt.NDArray[np.float64]


def ascii_map(scen: Scenario, truth: FloatArray) -> str:
    """The map as text, one character per cell, with coordinates."""
    rows, cols = truth.shape
    chars = np.where(truth > scen.epsilon, "#", np.where(truth == 0.0, ".", ":")).astype("<U1")
    for cell in scen.supporter_route:
        chars[cell] = "o"
    chars[scen.supporter_route[0]] = "B"
    chars[scen.seeker_start] = "S"
    chars[scen.goal] = "G"
    pad = len(str(rows - 1))
    tens = " " * (pad + 1) + "".join(str(c // 10 % 10) if c % 10 == 0 else " " for c in range(cols))
    units = " " * (pad + 1) + "".join(str(c % 10) for c in range(cols))
    body = [f"{r:>{pad}} " + "".join(chars[r]) for r in range(rows)]
    return "\n".join([tens, units, *body])


def _box(ax: object, centre: tuple[int, int], window: int, colour: str, label: str) -> None:
    from matplotlib.patches import Rectangle

    h = window // 2
    ax.add_patch(  # type: ignore[attr-defined]
        Rectangle(
            (centre[1] - h - 0.5, centre[0] - h - 0.5),
            window,
            window,
            fill=False,
            edgecolor=colour,
            linewidth=1.5,
            label=label,
        )
    )


def draw_map(scen: Scenario, truth: FloatArray, out: Path, title: str) -> Path:
    """A PNG of the loaded map with both robots' start, goal, windows and the route."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, cols = truth.shape
    side = 7.0
    fig, ax = plt.subplots(figsize=(side * min(1.6, max(0.6, cols / rows)) + 1.5, side))
    ax.imshow(truth, cmap="gray_r", vmin=0.0, vmax=1.0, interpolation="nearest")
    route = np.array(scen.supporter_route)
    ax.plot(route[:, 1], route[:, 0], "-", color="#1f77b4", linewidth=2, label="Supporter route")
    _box(ax, scen.supporter_route[0], scen.supporter_window, "#1f77b4", "Supporter window")
    _box(ax, scen.seeker_start, scen.seeker_window, "#2ca02c", "Seeker window")
    ax.plot(*scen.seeker_start[::-1], "o", color="#2ca02c", markersize=9, label="Seeker start")
    ax.plot(*scen.goal[::-1], "*", color="#d62728", markersize=14, label="goal")
    ax.set_xlim(-0.5, cols - 0.5)  # a window's cells outside the map do not exist
    ax.set_ylim(rows - 0.5, -0.5)
    ax.set_xlabel("column")
    ax.set_ylabel("row")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return out


def cmd_map(args: argparse.Namespace) -> int:
    check_output(args.out, args.force)  # before any work; never over an existing picture
    scen = load_scenario(args.scenario)
    loaded = load(scen.map)
    truth = np.asarray(loaded.truth)
    rows, cols = truth.shape
    where = scen.map.file or f"generator {scen.map.generator}"
    share = drivable_share(truth, scen.epsilon)
    summary = (
        f"{scen.name}: {rows}x{cols} cells from {where} (crop {list(loaded.box)} of "
        f"{loaded.file_shape[0]}x{loaded.file_shape[1]}), {share:.0%} drivable at ε = {scen.epsilon}"
    )
    print(summary)
    for note in loaded.notes:
        print(f"warning: {note}")
    if args.ascii:
        print(ascii_map(scen, truth))
    if args.out:
        title = (
            f"{scen.name}: {rows}x{cols}, start {list(scen.seeker_start)}, goal {list(scen.goal)}"
        )
        print(f"figure: {draw_map(scen, truth, Path(args.out), title)}")
    try:
        run_config(scen, "as")
    except ScenarioError as exn:
        print(f"commap map: this scenario cannot run yet: {exn}", file=sys.stderr)
        return 1
    return 0
