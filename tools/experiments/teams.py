"""What a team buys: the experiment over team sizes, K Supporters and M Seekers (issue 21).

Every size runs the same simulations (``experiment.variant``): robot 0 of each role is drawn as
in the pair's experiment, so the K = M = 1 row is the pair's table; Supporters and Seekers 1..
are drawn from streams of their own, so the K = 2 row adds a Supporter to the K = 1 row's
episodes and changes nothing else. U has no Supporter: its column is the same for every K.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from world.errors import ScenarioError
from world.scenario import Scenario

from .experiment import FRAMEWORKS, run_experiment, tables

SIZES = ((1, 1), (2, 1), (3, 1), (1, 2), (2, 2), (3, 2))  # (K Supporters, M Seekers)


def with_team(base: Scenario, supporters: int, seekers: int) -> Scenario:
    """``base`` with ``supporters`` Supporters and ``seekers`` Seekers; robots 1.. are
    placeholders (copies of robot 0) that every simulation draws anew."""
    if base.vary == "none":
        raise ScenarioError(
            f"{base.source}: a team-size table needs a scenario that varies between simulations "
            '(vary = "supporter_start" or "seeker_endpoints")'
        )
    return base.replace(
        more_routes=(base.supporter_route,) * (supporters - 1),
        more_seekers=(base.seekers[0],) * (seekers - 1),
    )


def team_table(
    base: Scenario,
    sims: int,
    seed: int = 0,
    jobs: int = 1,
    sizes: tuple[tuple[int, int], ...] = SIZES,
    done: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Per team size: each framework's r_time, r_oracle, failures, reached, and the bits (per
    simulation in total, and per link) over the same ``sims`` simulations; ``done`` is called
    with each row as soon as it is complete."""
    rows = []
    for k, m in sizes:
        results = run_experiment(with_team(base, k, m), sims, seed, jobs)
        tb = tables(results)
        row: dict[str, Any] = {"K": k, "M": m, "sims": sims, "ties": tb["paper"]["ties"]}
        for f in FRAMEWORKS:
            fw = tb["frameworks"][f]
            bits = np.mean([r.runs[f]["paper_bits"] for r in results])
            row[f] = {
                "r_time": fw["r_time"],
                "r_oracle": fw["r_oracle"],
                "failures": fw["failures"],
                "reached": fw["reached"],
                "bits": float(bits),
                "bits_per_link": float(bits / (k * m)) if f != "U" else 0.0,
            }
        row["AS"]["r_bits"] = tb["frameworks"]["AS"]["r_bits"]
        rows.append(row)
        if done is not None:
            done(row)
    return rows


def markdown_team_table(rows: list[dict[str, Any]], name: str) -> str:
    """The table as Markdown (docs/results.md, "Teams")."""
    head = (
        f"| {name} | K | M | r_oracle FI | r_oracle AS | r_oracle U | r_time AS | failures "
        "FI / AS / U | ties | AS bits / sim | AS bits / link | r_bits AS |"
    )
    lines = [head, "|" + "---|" * 12]
    for r in rows:
        fi, as_, u = r["FI"], r["AS"], r["U"]
        lines.append(
            f"| | {r['K']} | {r['M']} | {fi['r_oracle']:.3f} | {as_['r_oracle']:.3f} | "
            f"{u['r_oracle']:.3f} | {as_['r_time']:.3f} | {fi['failures']} / {as_['failures']} / "
            f"{u['failures']} | {r['ties']} | {as_['bits']:.0f} | {as_['bits_per_link']:.0f} | "
            f"{as_['r_bits']:.3f} |"
        )
    return "\n".join(lines)
