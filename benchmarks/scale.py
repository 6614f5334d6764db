"""Step cost against map size: median CPU ms per step and the peak RSS of a ``commap run``.

For each size N the realistic scenario is scaled to an N×N map (``scaled_scenario``): the
generator draws a floor plan of N×N cells with rooms of the usual size (a larger building, not a
zoomed one), the Seeker's start, its goal and the Supporter's start are the 64² scenario's
positions times N/64 (moved to the nearest free cell, so the Seeker crosses a map N/64 times as
wide), the Supporter flies its usual T_B,max = 60 ticks, and the episode is capped at
``60 + --after`` steps (a benchmark of step time needs no full crossing at 1024²). Per tick the
CPU time of the two agents' work (``time.process_time`` around the lockstep step) is taken;
the medians over the ticks with the Supporter flying and after its route are printed with the
1024/64 (largest/smallest) ratios, and the peak RSS (``ru_maxrss``) of a ``commap run``
subprocess of the same scenario.

``--map FILE`` instead runs one whole AS episode on a map file at its native size (a ROS map
YAML or a Moving AI ``.map``), with the start and goal the two free cells farthest apart of a
rough grid, and prints seconds per step. ``--map-scale K`` first writes a copy of a Moving AI map
with every cell repeated as a K×K block of the same terrain (a larger building with the same
plan, as a finer scan of it would give): the Moving AI maps in ``benchmarks/suite/maps/`` are all
smaller than 512², and this is how the benchmark runs one at 512² or more (den020d, 118×89, at
``--map-scale 6`` is 708×534). The map loader itself never up-samples.

    python benchmarks/scale.py --sizes 64,256,1024 [--json OUT] [--after 40] [--quick]
    python benchmarks/scale.py --map benchmarks/suite/maps/turtlebot3_world.yaml
    python benchmarks/scale.py --map benchmarks/suite/maps/den020d.map --map-scale 6
"""

from __future__ import annotations

import tools  # noqa: F401  first: one BLAS thread per process, as in every commap command

# isort: split
import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from tools.experiments.inprocess import InProcessRobots
from world.episode import Episode, Window, lockstep, run_config
from world.mapsource import build_map
from world.scenario import MapSpec, Scenario, load_scenario

BASE_SIZE = 64
T_MAX = 60


def _free_near(truth: np.ndarray, cell: tuple[int, int], eps: float) -> tuple[int, int]:
    """The free cell (x ≤ ε, not on the border) nearest to ``cell`` in the largest 4-connected
    free region, so that a start and a goal picked this way are joined (a scaled map's rooms need
    not connect where the 64² map's did)."""
    from scipy.ndimage import label

    free = truth <= eps
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
    lab, _ = label(free)  # the default structure is the 4-neighbourhood
    free = lab == np.argmax(np.bincount(lab.ravel())[1:]) + 1
    r, c = np.nonzero(free)
    i = int(np.argmin((r - cell[0]) ** 2 + (c - cell[1]) ** 2))
    return int(r[i]), int(c[i])


def scaled_doc(size: int, after: int, t_max: int = T_MAX) -> dict[str, Any]:
    """The realistic scenario's TOML document scaled to ``size``² (see the module docstring)."""
    base = load_scenario("realistic")
    k = size / BASE_SIZE
    doc: dict[str, Any] = {
        "name": f"realistic-{size}",
        "max_steps": t_max + after,
        "map": {"generator": "realistic", "size": size, "seed": base.map.seed},
        "seeker": {"window": base.seeker_window},
        "supporter": {"route": "family", "t_max": t_max, "window": base.supporter_window},
        "planner": {"a": base.a, "epsilon": base.epsilon},
        "encoder": {
            "sigma": base.sigma,
            "n_m": base.n_m,
            "codebook": base.codebook,
            "lambda0": base.lambda0,
        },
    }
    truth = build_map(MapSpec(generator="realistic", size=(size, size), seed=base.map.seed))
    scale = lambda c: (round(c[0] * k), round(c[1] * k))  # noqa: E731
    start = _free_near(truth, scale(base.seeker_start), base.epsilon)
    goal = _free_near(truth, scale(base.goal), base.epsilon)
    doc["seeker"] |= {"start": list(start), "goal": list(goal)}
    doc["supporter"]["start"] = list(scale(base.supporter_route[0]))
    return doc


def _toml(doc: dict[str, Any]) -> str:
    """The few value types a scenario uses, as TOML (the standard library only reads TOML)."""

    def value(v: Any) -> str:
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    lines = [f"{k} = {value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines += [f"{kk} = {value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


class TimedRobots(InProcessRobots):
    """The in-process robots, recording the CPU time of each tick."""

    def __init__(self, *args: Any, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.cpu: list[tuple[bool, float]] = []  # (supporter flying, CPU seconds)

    def step(
        self,
        tick: int,
        seekers: dict[int, Window],
        supporters: dict[int, Window],
        ahead: dict[int, Window],
    ):  # type: ignore[no-untyped-def]
        t0 = time.process_time()
        out = super().step(tick, seekers, supporters, ahead)
        self.cpu.append((bool(supporters), time.process_time() - t0))  # a Supporter still flies
        return out


def step_times(scen: Scenario) -> tuple[list[float], list[float], Episode]:
    """CPU seconds of every tick with the Supporter flying and after its route, and the episode."""
    cfg = run_config(scen, "as")
    robots = TimedRobots(cfg)
    ep = lockstep(scen, cfg, robots)
    flying = [s for f, s in robots.cpu if f]
    after = [s for f, s in robots.cpu if not f]
    return flying, after, ep


def peak_rss_mb(scenario_file: Path) -> float:
    """Peak RSS (MB) of a ``commap run`` of ``scenario_file`` in a subprocess."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    proc = subprocess.run(
        [sys.executable, "-m", "tools.cli", "run", "--scenario", str(scenario_file)],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode not in (0, 3):  # 3: stopped at the step cap, which the benchmark sets
        raise RuntimeError(f"commap run failed ({proc.returncode}): {proc.stderr.strip()[-400:]}")
    after = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(before, after) / 1024.0  # ru_maxrss is in KiB on Linux


def map_doc(file: str) -> dict[str, Any]:
    """An AS scenario on ``file`` at its native size: start and goal in the largest free region,
    near its top-left and bottom-right corners; the Supporter flies 60 ticks from the west."""
    from scipy.ndimage import label

    base = load_scenario("realistic")
    truth = build_map(MapSpec(file=str(Path(file).resolve())))
    rows, cols = truth.shape
    free = truth <= base.epsilon
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
    lab, _ = label(free)
    biggest = np.argmax(np.bincount(lab.ravel())[1:]) + 1
    region = np.where(lab == biggest, 0.0, 1.0)
    start = _free_near(region, (rows // 10, cols // 10), 0.5)
    goal = _free_near(region, (rows - 1 - rows // 10, cols - 1 - cols // 10), 0.5)
    doc = scaled_doc(BASE_SIZE, 0)
    doc["name"] = Path(file).stem
    doc["max_steps"] = 4 * (rows + cols)
    doc["map"] = {"file": str(Path(file).resolve())}
    doc["seeker"] |= {"start": list(start), "goal": list(goal)}
    doc["supporter"]["start"] = [rows // 2, 3]
    return doc


def scaled_movingai(file: str, k: int, out: Path) -> Path:
    """A copy of the Moving AI map ``file`` with every cell a ``k``×``k`` block, written to ``out``."""
    lines = Path(file).read_text().splitlines()
    at = next(i for i, line in enumerate(lines) if line.strip() == "map")
    header = {w[0]: w[1] for w in (line.split() for line in lines[:at]) if len(w) == 2}
    rows = [line.rstrip("\r") for line in lines[at + 1 : at + 1 + int(header["height"])]]
    big = ["".join(ch * k for ch in row) for row in rows for _ in range(k)]
    out.write_text(
        f"type {header.get('type', 'octile')}\nheight {len(big)}\nwidth {len(big[0])}\nmap\n"
        + "\n".join(big)
        + "\n"
    )
    return out


def run_map(file: str, scale: int = 1) -> dict[str, Any]:
    """One whole AS episode on ``file`` at native size (or each cell ``scale``×``scale``):
    seconds per step (CPU and wall)."""
    name = file if scale == 1 else f"{file} ×{scale}"
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "map.toml"
        if scale > 1:
            file = str(scaled_movingai(file, scale, Path(tmp) / f"{Path(file).stem}-x{scale}.map"))
        path.write_text(_toml(map_doc(file)))
        scen = load_scenario(str(path))
        t0 = time.perf_counter()
        flying, aft, ep = step_times(scen)
        wall = time.perf_counter() - t0
    shape = build_map(scen.map).shape
    cpu = flying + aft
    return {
        "map": name,
        "shape": list(shape),
        "steps": ep.steps,
        "reached": ep.reached,
        "cpu_s_per_step": sum(cpu) / len(cpu),
        "wall_s_per_step": wall / ep.steps,
        "median_ms_supporter": _median_ms(flying),
        "median_ms_after": _median_ms(aft),
    }


def _median_ms(xs: list[float]) -> float:
    return 1000.0 * statistics.median(xs) if xs else float("nan")


def run_sizes(sizes: list[int], after: int, rss: bool, t_max: int = T_MAX) -> list[dict[str, Any]]:
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            doc = scaled_doc(n, after, t_max)
            path = Path(tmp) / f"realistic-{n}.toml"
            path.write_text(_toml(doc))
            flying, aft, ep = step_times(load_scenario(str(path)))
            row = {
                "size": n,
                "step_ms_supporter": _median_ms(flying),
                "step_ms_after": _median_ms(aft),
                "steps": ep.steps,
                "peak_rss_mb": peak_rss_mb(path) if rss else float("nan"),
            }
            print(
                f"{n:5d}²: {row['step_ms_supporter']:8.1f} ms flying  {row['step_ms_after']:8.1f} ms after"
                f"  ({ep.steps} steps)  peak RSS {row['peak_rss_mb']:.0f} MB",
                flush=True,
            )
            out.append(row)
    return out


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--sizes", default="64,256,1024", help="map sizes, comma-separated")
    p.add_argument("--after", type=int, default=40, help="steps measured after the route")
    p.add_argument("--json", help="write the figures to this JSON file")
    p.add_argument("--no-rss", action="store_true", help="skip the commap run subprocesses")
    p.add_argument("--map", help="run one whole AS episode on this map file at native size")
    p.add_argument(
        "--map-scale", type=int, default=1, help="with --map (Moving AI): each cell as K×K cells"
    )
    p.add_argument("--t-max", type=int, default=T_MAX, help="ticks the Supporter flies")
    p.add_argument("--quick", action="store_true", help="sizes 32,64, 10 ticks flying, 5 after")
    args = p.parse_args()
    if args.map:
        r = run_map(args.map, args.map_scale)
        print(
            f"{r['map']} ({r['shape'][0]}×{r['shape'][1]}): "
            f"{'reached the goal' if r['reached'] else 'stopped at the cap'} in {r['steps']} steps, "
            f"{r['wall_s_per_step']:.3f} s per step (wall), {r['cpu_s_per_step']:.3f} s CPU; median "
            f"{r['median_ms_supporter']:.1f} ms flying, {r['median_ms_after']:.1f} ms after"
        )
        if args.json:
            Path(args.json).write_text(json.dumps(r, indent=1))
        return
    sizes = [int(s) for s in args.sizes.split(",")]
    after, rss, t_max = args.after, not args.no_rss, args.t_max
    if args.quick:
        sizes, after, t_max = [32, 64], 5, 10
    rows = run_sizes(sizes, after, rss, t_max)
    lo, hi = rows[0], rows[-1]
    for col in ("step_ms_supporter", "step_ms_after", "peak_rss_mb"):
        print(f"{hi['size']}/{lo['size']} {col}: {hi[col] / lo[col]:.2f}×")
    if args.json:
        Path(args.json).write_text(json.dumps({"sizes": rows}, indent=1))


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    main()
