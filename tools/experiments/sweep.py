"""The λ₀ sweep: the bandwidth/time trade-off of AS, with FI and U as reference points.

For each simulation the variant is drawn as in the experiment; FI and U run once (they do not
depend on λ₀) and AS once per encoder method and λ₀. The time axis is ``r_oracle`` (cost over
the optimal path on the true map), which does not depend on which other frameworks ran. With
several methods, each draws its own curve over the same simulations. Each point and reference
counts the simulations that reached the goal (``reached``, of ``sims``): a ratio over a run that
stopped at the step cap is not one, and ``commap sweep`` prints ``-`` for it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from world.scenario import Scenario

from .experiment import variant
from .inprocess import oracle_cost, run_episode


def _task(args: tuple[Scenario, int, int, float | None, str]) -> dict[str, Any]:
    scen, seed, s, lam, method = args
    v, _ = variant(scen, seed, s)
    if lam is None:
        fi, u = run_episode(v, "fi"), run_episode(v, "u")
        return {
            "s": s,
            "fi_cost": fi.cost,
            "fi_bits": fi.paper_bits,
            "u_cost": u.cost,
            "oracle": oracle_cost(v),
            "fi_reached": fi.reached,
            "u_reached": u.reached,
        }
    ep = run_episode(v.replace(lambda0=lam, method=method), "as")
    return {
        "s": s,
        "lambda0": lam,
        "method": method,
        "cost": ep.cost,
        "bits": ep.paper_bits,
        "reached": ep.reached,
    }


def run_sweep(
    scen: Scenario,
    lambdas: list[float],
    sims: int,
    seed: int = 0,
    jobs: int = 1,
    methods: tuple[str, ...] | None = None,
    progress: Callable[[Iterator[dict[str, Any]], int], Iterator[dict[str, Any]]] | None = None,
    cluster: str | None = None,
) -> dict[str, Any]:
    """The baseline (FI, U, oracle) and AS at each λ₀, over ``sims`` simulations: ``points`` for
    the scenario's method, ``methods`` every method's points (``methods`` defaults to the
    scenario's own); ``progress`` wraps the stream of finished episodes (a progress bar)."""
    methods = methods or (scen.method,)
    tasks: list[tuple[Scenario, int, int, float | None, str]] = [
        (scen, seed, s, None, "") for s in range(sims)
    ]
    tasks += [(scen, seed, s, lam, m) for m in methods for lam in lambdas for s in range(sims)]
    wrap = progress or (lambda it, n: it)
    if cluster:
        from .cluster import cluster_map  # Dask only when asked for

        results = list(wrap(cluster_map(cluster, _task, tasks), len(tasks)))
    elif jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            results = list(wrap(pool.map(_task, tasks), len(tasks)))
    else:
        results = list(wrap((_task(t) for t in tasks), len(tasks)))
    base = {r["s"]: r for r in results if "lambda0" not in r}
    curves = {m: _points(results, base, lambdas, m) for m in methods}
    return {
        "scenario": scen.name,
        "sims": sims,
        "seed": seed,
        "points": curves.get(scen.method, curves[methods[0]]),
        "methods": curves,
        "FI": {
            "r_oracle": float(np.mean([b["fi_cost"] / b["oracle"] for b in base.values()])),
            "reached": sum(bool(b["fi_reached"]) for b in base.values()),
        },
        "U": {
            "r_oracle": float(np.mean([b["u_cost"] / b["oracle"] for b in base.values()])),
            "reached": sum(bool(b["u_reached"]) for b in base.values()),
        },
    }


def _points(
    results: list[dict[str, Any]], base: dict[int, Any], lambdas: list[float], method: str
) -> list[dict[str, float]]:
    points = []
    for lam in lambdas:
        rows = [r for r in results if r.get("lambda0") == lam and r.get("method") == method]
        points.append(
            {
                "lambda0": lam,
                "r_oracle": float(np.mean([r["cost"] / base[r["s"]]["oracle"] for r in rows])),
                "r_bits": float(
                    np.mean(
                        [
                            r["bits"] / base[r["s"]]["fi_bits"]
                            for r in rows
                            if base[r["s"]]["fi_bits"]
                        ]
                    )
                ),
                "reached": sum(bool(r["reached"]) for r in rows),
            }
        )
    return points
