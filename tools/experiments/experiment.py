"""The paper's experiments (Sec. V): many episodes under FI, AS and U, and Tables I–II.

Each simulation ``s`` draws its variation from ``numpy.random.default_rng([seed, s])`` (so results
do not depend on ``--jobs``): the realistic experiment draws the Supporter's start, which selects a
route family (``world.routes``); the maze experiment draws a reachable pair of Seeker start and
goal; ``vary = "scen"`` takes simulation ``s``'s pair from the ``s``-th usable problem of the
map's Moving AI ``.scen`` (:func:`world.movingai_scen.scen_pairs`).
Metrics (paper eqs. ``acc_cost``, ``bit_ratio``, ``bit_ratio2``):

- ``failures``: simulations where the framework alone had the highest cost of the three; a
  simulation whose highest cost is shared by two frameworks counts for neither (the paper's own
  sums: Table I has 28 + 84 + 365 = 477 failures over 489 non-neutral simulations);
- ``ties``: simulations where two frameworks share the highest cost (the third is lower);
- ``neutral``: simulations where all three costs are equal;
- ``r_time``: mean of ``C_i / min_j C_j`` (the best framework of that simulation, as the paper);
- ``r_oracle``: mean of ``C_i / C_oracle`` (the optimal path on the true map: the lower bound);
- ``r_bits`` (AS): mean over simulations of ``Σ n_θ(AS) / Σ n_θ(FI)`` (not a ratio of sums);
- ``r_oracle_se``: the standard error of r_oracle; ``vs_U``: the mean of the per-simulation
  differences of r_oracle against U (the same simulations, so paired) and its standard error.

Several AS variants can run on the very same simulations (``frameworks``: ``AS`` is the
scenario's encoder method, ``AS:<method>`` another one, e.g. ``AS:paper``). A suffix
``@<route>`` picks the Supporter's route: ``@scout`` the online route (``protocol.scout``) from
the drawn start, for the same T_B,max, ``@fixed`` the scenario's own (what no suffix means), so
``FI,AS,AS@scout,FI@scout,U`` runs fixed and scout routes on the same simulations. An AS
variant's r_bits is against the FI of its own route (``FI@scout`` for ``AS@scout``) when that
ran, else against ``FI``. The paper's table is
FI, AS (or the first AS variant) and U; every variant is also counted in its own triple
(FI, variant, U), so its failures and r_time do not depend on which other variants ran.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from protocol.config import METHODS, SeekerSpec
from protocol.scout import ROUTES
from seeker.planner import cell_cost, plan
from tools.experiments.inprocess import run_episode
from world.episode import Episode
from world.errors import ScenarioError
from world.mapsource import build_map
from world.movingai_scen import scen_pairs
from world.routes import family_route, route_family
from world.scenario import Scenario

FRAMEWORKS = ("FI", "AS", "U")
Cell = tuple[int, int]
_MODE = {"FI": "fi", "AS": "as", "U": "u"}
MIN_MAZE_DISTANCE = 10
TIE = 1e-9


def variant(scen: Scenario, seed: int, s: int) -> tuple[Scenario, dict[str, Any]]:
    """Simulation ``s`` of an experiment on ``scen``: the scenario it runs and what was drawn.

    A team's robots 1.. are drawn too (unless ``vary = "none"``), each from its own stream, so
    robot 0's draw is the pair's: Supporter j ≥ 1 a uniform start and the family route it
    selects (``numpy.random.default_rng([seed, s, 1, j])``), Seeker i ≥ 1 a reachable start and
    goal at least ``MIN_MAZE_DISTANCE`` apart (``default_rng([seed, s, 2, i])``)."""
    v, drawn = _variant(scen, seed, s)
    if not scen.team or scen.vary == "none":
        return v, drawn
    truth = np.asarray(build_map(scen.map))
    routes = []
    for j, route in enumerate(scen.more_routes, 1):
        rng = np.random.default_rng([seed, s, 1, j])
        start = (int(rng.integers(0, truth.shape[0])), int(rng.integers(0, truth.shape[1])))
        routes.append(tuple(family_route(start, (truth.shape[0], truth.shape[1]), len(route))))
        drawn[f"supporter/{j}.start"] = list(start)
    seekers = []
    for i, sk in enumerate(scen.more_seekers, 1):
        start, goal = _endpoints(scen, truth, np.random.default_rng([seed, s, 2, i]))
        seekers.append(SeekerSpec(start, goal, sk.window))
        drawn[f"seeker/{i}.start"], drawn[f"seeker/{i}.goal"] = list(start), list(goal)
    return v.replace(more_routes=tuple(routes), more_seekers=tuple(seekers)), drawn


def _endpoints(scen: Scenario, truth: np.ndarray, rng: np.random.Generator) -> tuple[Cell, Cell]:
    """A reachable (start, goal) pair on free cells, at least ``MIN_MAZE_DISTANCE`` apart."""
    free = np.argwhere(truth <= scen.epsilon)
    cost = cell_cost(truth, scen.a, scen.epsilon)
    bound = truth.size * (scen.epsilon + scen.a)
    for _ in range(1000):
        a, b = free[rng.integers(0, len(free), size=2)]
        start, goal = (int(a[0]), int(a[1])), (int(b[0]), int(b[1]))
        if abs(start[0] - goal[0]) + abs(start[1] - goal[1]) < MIN_MAZE_DISTANCE:
            continue
        if plan(cost, start, goal).cost < bound:  # reachable through feasible cells only
            return start, goal
    raise ScenarioError(f"{scen.source}: found no reachable start/goal pair in 1000 draws")


def _variant(scen: Scenario, seed: int, s: int) -> tuple[Scenario, dict[str, Any]]:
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
        start, goal = _endpoints(scen, truth, rng)
        return scen.replace(seeker_start=start, goal=goal), {
            "start": list(start),
            "goal": list(goal),
        }
    if scen.vary == "scen":
        pairs = scen_pairs(scen.map, scen.epsilon)
        if s >= len(pairs):
            raise ScenarioError(
                f"{scen.source}: simulation {s} needs pair {s + 1} but map.scen has only "
                f"{len(pairs)} usable start/goal pairs on this grid; run at most {len(pairs)} sims"
            )
        p = pairs[s]
        drawn = {"start": list(p.start), "goal": list(p.goal), "scen_problem": p.index}
        return scen.replace(seeker_start=p.start, goal=p.goal), drawn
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
        "fly_bytes": ep.fly_bytes,
    }


_uninformed: dict[str, Episode] = {}  # per process: U does not depend on the Supporter


def parse_frameworks(spec: str) -> tuple[str, ...]:
    """``"FI,AS,AS:paper,AS@scout,U"`` as a checked tuple: FI and U are required (the paper's
    table and r_bits need them), each AS variant names a method of ``protocol.config.METHODS``,
    FI and AS variants may end in ``@<route>`` (``protocol.scout.ROUTES``; module docstring)."""
    names = tuple(x.strip() for x in spec.split(",") if x.strip())
    for n in names:
        if n in _MODE:
            continue
        base, at, route = n.partition("@")
        kind, _, method = base.partition(":")
        if (
            (at and route not in ROUTES)
            or (at and kind == "U")
            or (base != "FI" and (kind != "AS" or (method not in METHODS and base != "AS")))
        ):
            raise ScenarioError(
                f"--frameworks: {n!r} is not FI, U, AS or AS:<method> (method one of "
                f"{', '.join(METHODS)}), FI and AS optionally followed by @<route> "
                f"({', '.join(ROUTES)})"
            )
    if "FI" not in names or "U" not in names or len(names) < 3:
        raise ScenarioError(
            f"--frameworks {spec!r} must list FI, U and at least one AS variant or FI@<route>"
        )
    if len(set(names)) != len(names):
        raise ScenarioError(f"--frameworks {spec!r} lists a framework twice")
    return names


def as_variants(frameworks: tuple[str, ...]) -> list[str]:
    return [f for f in frameworks if f.startswith("AS")]


def paper_triple(frameworks: tuple[str, ...]) -> tuple[str, str, str]:
    """The three columns of the paper's table: FI, AS (or the first AS variant, or with none the
    first other framework, e.g. ``FI@scout``), U."""
    others = as_variants(frameworks) or [f for f in frameworks if f not in ("FI", "U")]
    return ("FI", "AS" if "AS" in frameworks else others[0], "U")


def _resolve(v: Scenario, fw: str) -> tuple[Scenario, str]:
    base, _, route = fw.partition("@")
    if route == "scout" and v.route == "fixed":
        v = v.scouting()
    if base.startswith("AS:"):
        return v.replace(method=base[3:]), "as"
    return v, _MODE[base]


def fi_of(fw: str, frameworks: tuple[str, ...]) -> str:
    """The FI an AS variant's r_bits is counted against: the FI of its own route if it ran."""
    _, at, route = fw.partition("@")
    own = f"FI@{route}" if at else "FI"
    return own if own in frameworks else "FI"


def _run(v: Scenario, fw: str) -> Episode:
    if fw != "U":
        scen, mode = _resolve(v, fw)
        return run_episode(scen, mode)
    # U never sees the route or the encoder parameters, so the realistic experiment (which varies
    # only the route) needs one U episode, not one per simulation; the memo is exact. The key
    # leaves the whole route out (a constant in its place): the route's start differs per run
    key = repr(
        v.replace(
            supporter_route=((0, 0),),
            more_routes=(),
            sigma=0.0,
            lambda0=0.0,
            codebook="",
            method="paper",
        )
    )
    if key not in _uninformed:
        _uninformed[key] = run_episode(v, "u")
    return _uninformed[key]


def simulate(
    scen: Scenario, seed: int, s: int, frameworks: tuple[str, ...] = FRAMEWORKS
) -> SimResult:
    """One simulation: the same drawn episode under every framework (a variant that resolves to
    the same scenario as one already run, e.g. ``AS`` and ``AS:paper``, is run once)."""
    v, drawn = variant(scen, seed, s)
    runs: dict[str, dict[str, Any]] = {}
    done: dict[str, dict[str, Any]] = {}
    oracle = 0.0
    for fw in frameworks:
        key = repr(_resolve(v, fw))
        if key not in done:
            ep = _run(v, fw)
            done[key] = _summary(ep)
            oracle = ep.oracle_cost
        runs[fw] = dict(done[key])
    return SimResult(s, drawn, oracle, runs)


def _worker(args: tuple[Scenario, int, int, tuple[str, ...]]) -> SimResult:
    return simulate(*args)


def run_experiment(
    scen: Scenario,
    sims: int,
    seed: int = 0,
    jobs: int = 1,
    progress: Callable[[Iterator[SimResult], int], Iterator[SimResult]] | None = None,
    frameworks: tuple[str, ...] = FRAMEWORKS,
    cluster: str | None = None,
) -> list[SimResult]:
    """``sims`` simulations in ``jobs`` processes (or on the Dask scheduler at ``cluster``),
    returned in simulation order."""
    tasks = [(scen, seed, s, frameworks) for s in range(sims)]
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


def _close(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.abs(x - y) <= TIE * np.maximum(1.0, np.maximum(np.abs(x), np.abs(y)))


def triple_counts(costs: np.ndarray) -> dict[str, Any]:
    """Failures, ties and neutral simulations of a ``(sims, 3)`` cost array, as the paper counts.

    A simulation is neutral when all three costs are equal; otherwise the framework with the
    highest cost fails, unless two share it (a tie, counted for neither).
    """
    best, worst = costs.min(axis=1), costs.max(axis=1)
    neutral = _close(worst, best)
    at_worst = np.stack([_close(costs[:, i], worst) for i in range(3)], axis=1)
    alone = (at_worst.sum(axis=1) == 1) & ~neutral
    return {
        "failures": [int((at_worst[:, i] & alone).sum()) for i in range(3)],
        "ties": int(((at_worst.sum(axis=1) == 2) & ~neutral).sum()),
        "neutral": int(neutral.sum()),
        "r_time": [float(np.mean(costs[:, i] / best)) for i in range(3)],
    }


def tables(results: list[SimResult], frameworks: tuple[str, ...] = FRAMEWORKS) -> dict[str, Any]:
    """The paper's metrics over ``results``; every AS variant also counted in its own triple."""
    triple = paper_triple(frameworks)
    oracle = np.array([r.oracle for r in results])

    def costs_of(names: tuple[str, ...]) -> np.ndarray:
        return np.array([[r.runs[f]["cost"] for f in names] for r in results], dtype=float)

    paper = triple_counts(costs_of(triple))
    out: dict[str, Any] = {
        "sims": len(results),
        "frameworks": {},
        "paper": {"columns": list(triple), "ties": paper["ties"], "neutral": paper["neutral"]},
    }
    for f in frameworks:
        own = paper
        col = triple.index(f) if f in triple else 1
        if f not in triple:
            own = triple_counts(costs_of(("FI", f, "U")))
        c = costs_of((f,))[:, 0]
        out["frameworks"][f] = {
            "failures": own["failures"][col],
            "ties": own["ties"],
            "neutral": own["neutral"],
            "r_time": own["r_time"][col],
            "r_oracle": float(np.mean(c / oracle)),
            "r_oracle_se": _se(c / oracle),
            "reached": int(sum(r.runs[f]["reached"] for r in results)),
            # runs stopped short of the goal: their cost (and so every ratio over them) is
            # partial; the printed tables show none of those ratios (ratio_or_dash)
            "unfinished": int(sum(not r.runs[f]["reached"] for r in results)),
            "mean_steps": float(np.mean([r.runs[f]["steps"] for r in results])),
            "paper_bits": int(sum(r.runs[f]["paper_bits"] for r in results)),
            "payload_bytes": int(sum(r.runs[f]["payload_bytes"] for r in results)),
        }
        if f.startswith("AS"):
            fi = fi_of(f, frameworks)
            ratios = [
                r.runs[f]["paper_bits"] / r.runs[fi]["paper_bits"]
                for r in results
                if r.runs[fi]["paper_bits"]
            ]
            out["frameworks"][f]["r_bits"] = float(np.mean(ratios)) if ratios else float("nan")
    if "U" in frameworks:  # each framework against U on the same simulations (paired)
        u = costs_of(("U",))[:, 0] / oracle
        for f in frameworks:
            d = costs_of((f,))[:, 0] / oracle - u
            out["frameworks"][f]["vs_U"] = {"diff": float(np.mean(d)), "se": _se(d)}
    out["oracle"] = {"mean_cost": float(oracle.mean())}
    out["rows"] = [dataclasses.asdict(r) for r in results]
    return out


def _se(x: np.ndarray) -> float:
    """The standard error of the mean of ``x`` (sample standard deviation / √n; 0 for n < 2)."""
    return float(np.std(x, ddof=1) / np.sqrt(x.size)) if x.size > 1 else 0.0


COST_ROWS = ("failures", "ties", "neutral", "r_time")  # compare the costs of a whole triple


def unfinished(fw: dict[str, Any], sims: int) -> int:
    """Runs of a framework that did not reach the goal (the step cap): their cost stops short."""
    return sims - int(fw.get("reached", sims))


def ratio_or_dash(
    fw: dict[str, dict[str, Any]], key: str, f: str, sims: int, triple: tuple[str, ...]
) -> Any:
    """``fw[f][key]``, or None when it is a ratio or comparison over a run that did not reach
    the goal (a cost that stops short is no cost of the path: never printed as if it were)."""
    over = (f,) if key == "r_oracle" else (f, fi_of(f, tuple(fw))) if key == "r_bits" else triple
    if key in (*COST_ROWS, "r_bits", "r_oracle") and any(
        unfinished(fw[g], sims) for g in over if g in fw
    ):
        return None
    return fw[f].get(key)


def default_jobs() -> int:
    return max(1, len(os.sched_getaffinity(0)))
