"""The λ₀ sweep: the bandwidth/time trade-off of AS, with FI and U as reference points.

For each simulation the variant is drawn as in the experiment; FI and U run once (they do not
depend on λ₀) and AS once per λ₀. The time axis is ``r_oracle`` (cost over the optimal path on
the true map), which does not depend on which other frameworks ran.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from world.scenario import Scenario

from .experiment import variant
from .inprocess import oracle_cost, run_episode


def _task(args: tuple[Scenario, int, int, float | None]) -> dict[str, Any]:
    scen, seed, s, lam = args
    v, _ = variant(scen, seed, s)
    if lam is None:
        fi, u = run_episode(v, "fi"), run_episode(v, "u")
        return {
            "s": s,
            "fi_cost": fi.cost,
            "fi_bits": fi.paper_bits,
            "u_cost": u.cost,
            "oracle": oracle_cost(v),
        }
    ep = run_episode(v.replace(lambda0=lam), "as")
    return {"s": s, "lambda0": lam, "cost": ep.cost, "bits": ep.paper_bits}


def run_sweep(
    scen: Scenario,
    lambdas: list[float],
    sims: int,
    seed: int = 0,
    jobs: int = 1,
    cluster: str | None = None,
) -> dict[str, Any]:
    tasks: list[tuple[Scenario, int, int, float | None]] = [
        (scen, seed, s, None) for s in range(sims)
    ]
    tasks += [(scen, seed, s, lam) for lam in lambdas for s in range(sims)]
    if cluster:
        from .cluster import cluster_map  # Dask only when asked for

        results = list(cluster_map(cluster, _task, tasks))
    elif jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            results = list(pool.map(_task, tasks))
    else:
        results = [_task(t) for t in tasks]
    base = {r["s"]: r for r in results if "lambda0" not in r}
    points = []
    for lam in lambdas:
        rows = [r for r in results if r.get("lambda0") == lam]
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
            }
        )
    return {
        "scenario": scen.name,
        "sims": sims,
        "seed": seed,
        "points": points,
        "FI": {"r_oracle": float(np.mean([b["fi_cost"] / b["oracle"] for b in base.values()]))},
        "U": {"r_oracle": float(np.mean([b["u_cost"] / b["oracle"] for b in base.values()]))},
    }
