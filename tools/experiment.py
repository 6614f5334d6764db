"""The paper's experiments (Sec. V): many episodes under FI, AS and U, and Tables I–II.

Each simulation ``s`` draws its variation from ``numpy.random.default_rng([seed, s])`` (so results
do not depend on ``--jobs``): the realistic experiment draws the Supporter's start, which selects a
route family (``world.routes``); the maze experiment draws a reachable pair of Seeker start and
goal. Metrics (paper eqs. ``acc_cost``, ``bit_ratio``, ``bit_ratio2``):

- ``failures``: simulations where the framework had the highest cost of the three (ties for the
  highest count for each tied framework), neutral ones excluded;
- ``neutral``: simulations where all three costs are equal;
- ``r_time``: mean of ``C_i / min_j C_j`` (the best framework of that simulation, as the paper);
- ``r_oracle``: mean of ``C_i / C_oracle`` (the optimal path on the true map: the lower bound);
- ``r_bits`` (AS): mean of ``Σ n_θ(AS) / Σ n_θ(FI)``.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from seeker.planner import cell_cost, plan
from tools.inprocess import run_episode
from world.episode import Episode
from world.errors import ScenarioError
from world.mapsource import build_map
from world.routes import family_route, route_family
from world.scenario import Scenario

FRAMEWORKS = ("FI", "AS", "U")
_MODE = {"FI": "fi", "AS": "as", "U": "u"}
MIN_MAZE_DISTANCE = 10
TIE = 1e-9


def variant(scen: Scenario, seed: int, s: int) -> tuple[Scenario, dict[str, Any]]:
    """Simulation ``s`` of an experiment on ``scen``: the scenario it runs and what was drawn."""
    rng = np.random.default_rng([seed, s])
    truth = np.asarray(build_map(scen.map))
    shape = truth.shape
    if scen.vary == "supporter_start":
        start = (int(rng.integers(0, shape[0])), int(rng.integers(0, shape[1])))
        route = family_route(start, (shape[0], shape[1]), scen.t_max)
        return scen.replace(supporter_route=tuple(route)), {
            "supporter_start": list(start),
            "family": route_family(start, (shape[0], shape[1])),
        }
    if scen.vary == "seeker_endpoints":
        free = np.argwhere(truth <= scen.epsilon)
        cost = cell_cost(truth, scen.a, scen.epsilon)
        bound = truth.size * (scen.epsilon + scen.a)
        for _ in range(1000):
            a, b = free[rng.integers(0, len(free), size=2)]
            start, goal = (int(a[0]), int(a[1])), (int(b[0]), int(b[1]))
            if abs(start[0] - goal[0]) + abs(start[1] - goal[1]) < MIN_MAZE_DISTANCE:
                continue
            if plan(cost, start, goal).cost < bound:  # reachable through feasible cells only
                return scen.replace(seeker_start=start, goal=goal), {
                    "start": list(start),
                    "goal": list(goal),
                }
        raise ScenarioError(f"{scen.source}: found no reachable start/goal pair in 1000 draws")
    return scen, {}


@dataclass(frozen=True, slots=True)
class SimResult:
    index: int
    drawn: dict[str, Any]
    oracle: float
    runs: dict[str, dict[str, Any]]


def _summary(ep: Episode) -> dict[str, Any]:
    return {
        "cost": ep.cost,
        "steps": ep.steps,
        "reached": ep.reached,
        "paper_bits": ep.paper_bits,
        "payload_bytes": ep.payload_bytes,
        "path_bits": ep.path_bits,
        "messages": ep.messages,
    }


_uninformed: dict[str, Episode] = {}  # per process: U does not depend on the Supporter


def _run(v: Scenario, fw: str) -> Episode:
    if fw != "U":
        return run_episode(v, _MODE[fw])
    # U never sees the route or the encoder parameters, so the realistic experiment (which varies
    # only the route) needs one U episode, not one per simulation; the memo is exact. The key
    # leaves the whole route out (a constant in its place): the route's start differs per run
    key = repr(v.replace(supporter_route=((0, 0),), sigma=0.0, lambda0=0.0, codebook=""))
    if key not in _uninformed:
        _uninformed[key] = run_episode(v, "u")
    return _uninformed[key]


def simulate(scen: Scenario, seed: int, s: int) -> SimResult:
    """One simulation: the same drawn episode under FI, AS and U."""
    v, drawn = variant(scen, seed, s)
    runs = {}
    oracle = 0.0
    for fw in FRAMEWORKS:
        ep = _run(v, fw)
        runs[fw] = _summary(ep)
        oracle = ep.oracle_cost
    return SimResult(s, drawn, oracle, runs)


def _worker(args: tuple[Scenario, int, int]) -> SimResult:
    return simulate(*args)


def run_experiment(
    scen: Scenario,
    sims: int,
    seed: int = 0,
    jobs: int = 1,
    progress: Callable[[Iterator[SimResult], int], Iterator[SimResult]] | None = None,
    cluster: str | None = None,
) -> list[SimResult]:
    """``sims`` simulations in ``jobs`` processes (or on the Dask scheduler at ``cluster``),
    returned in simulation order."""
    tasks = [(scen, seed, s) for s in range(sims)]
    it: Iterator[SimResult]
    if cluster:
        from .cluster import cluster_map  # Dask only when asked for

        it = cluster_map(cluster, _worker, tasks)
        return list(progress(it, sims) if progress else it)
    if jobs <= 1:
        it = (simulate(*t) for t in tasks)
        return list(progress(it, sims) if progress else it)
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        it = pool.map(_worker, tasks, chunksize=1)
        return list(progress(it, sims) if progress else it)


def tables(results: list[SimResult]) -> dict[str, Any]:
    """The paper's metrics over ``results``."""
    costs = np.array([[r.runs[f]["cost"] for f in FRAMEWORKS] for r in results])
    best = costs.min(axis=1)
    worst = costs.max(axis=1)
    neutral = (worst - best) <= TIE * np.maximum(1.0, best)
    oracle = np.array([r.oracle for r in results])
    out: dict[str, Any] = {"sims": len(results), "frameworks": {}}
    for i, f in enumerate(FRAMEWORKS):
        is_worst = (np.abs(costs[:, i] - worst) <= TIE * np.maximum(1.0, worst)) & ~neutral
        out["frameworks"][f] = {
            "failures": int(is_worst.sum()),
            "neutral": int(neutral.sum()),
            "r_time": float(np.mean(costs[:, i] / best)),
            "r_oracle": float(np.mean(costs[:, i] / oracle)),
            "reached": int(sum(r.runs[f]["reached"] for r in results)),
            "mean_steps": float(np.mean([r.runs[f]["steps"] for r in results])),
            "paper_bits": int(sum(r.runs[f]["paper_bits"] for r in results)),
            "payload_bytes": int(sum(r.runs[f]["payload_bytes"] for r in results)),
        }
    ratios = [
        r.runs["AS"]["paper_bits"] / r.runs["FI"]["paper_bits"]
        for r in results
        if r.runs["FI"]["paper_bits"]
    ]
    out["frameworks"]["AS"]["r_bits"] = float(np.mean(ratios)) if ratios else float("nan")
    out["oracle"] = {"mean_cost": float(oracle.mean())}
    out["rows"] = [dataclasses.asdict(r) for r in results]
    return out


def default_jobs() -> int:
    return max(1, len(os.sched_getaffinity(0)))
