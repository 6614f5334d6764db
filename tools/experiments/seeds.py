"""Map seeds of the realistic generator: the scan that picked the built-in map, and a table over
consecutive seeds so a reader also sees the typical map.

The built-in realistic scenario uses map seed 52, picked from :func:`scan` as the seed on which
the uninformed Seeker fares worst (U's cost over the optimal path, from the built-in start to the
built-in goal). On another seed the built-in start or goal may be a wall: each is moved to the
nearest free cell (Manhattan, then row-major) of the map's largest feasible component.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from scipy import ndimage

from world.mapsource import build_map
from world.scenario import Scenario, load_scenario

from .experiment import as_variants, run_experiment, tables
from .inprocess import run_episode

Cell = tuple[int, int]


def on_seed(scen: Scenario, seed: int) -> Scenario:
    """``scen`` on realistic map seed ``seed``, its start and goal moved onto free cells."""
    v = scen.replace(map=dataclasses.replace(scen.map, seed=seed))
    truth = np.asarray(build_map(v.map))
    lab, n = ndimage.label(truth <= v.epsilon)
    if n == 0:
        raise ValueError(f"map seed {seed} has no feasible cell")
    comp = int(np.bincount(lab.ravel())[1:].argmax()) + 1
    free = np.argwhere(lab == comp)

    def near(p: Cell) -> Cell:
        d = np.abs(free - np.asarray(p)).sum(axis=1)
        r, c = free[int(d.argmin())]
        return (int(r), int(c))

    return v.replace(seeker_start=near(scen.seeker_start), goal=near(scen.goal))


def scan(seeds: list[int], base: str = "realistic") -> list[dict[str, Any]]:
    """U's cost over the optimal path per map seed, worst first (how seed 52 was picked)."""
    scen = load_scenario(base)
    rows = []
    for seed in seeds:
        v = on_seed(scen, seed)
        ep = run_episode(v, "u")
        rows.append(
            {
                "seed": seed,
                "start": list(v.seeker_start),
                "goal": list(v.goal),
                "u_ratio": ep.cost / ep.oracle_cost,
                "reached": ep.reached,
            }
        )
    return sorted(rows, key=lambda r: -r["u_ratio"])


def seed_table(
    seeds: list[int],
    sims: int,
    frameworks: tuple[str, ...],
    seed: int = 0,
    jobs: int = 1,
    base: str = "realistic",
) -> dict[str, Any]:
    """The experiment on every map seed; per framework the mean over seeds of each seed's mean
    r_time, r_oracle (and r_bits for AS variants) and their spread (standard deviation)."""
    scen = load_scenario(base)
    per_seed = []
    for s in seeds:
        tb = tables(
            run_experiment(on_seed(scen, s), sims, seed, jobs, frameworks=frameworks), frameworks
        )
        tb.pop("rows")
        per_seed.append({"seed": s, "frameworks": tb["frameworks"]})
    summary: dict[str, Any] = {}
    for f in frameworks:
        keys = ["r_time", "r_oracle"] + (["r_bits"] if f in as_variants(frameworks) else [])
        summary[f] = {
            k: {
                "mean": float(np.mean([p["frameworks"][f][k] for p in per_seed])),
                "std": float(np.std([p["frameworks"][f][k] for p in per_seed])),
            }
            for k in keys
        }
    return {"seeds": seeds, "sims": sims, "per_seed": per_seed, "summary": summary}
