"""The map suite: every scenario of ``benchmarks/suite/`` plus the two built-ins, each encoder
method on the very same simulations, in one table (scenario × variant: r_oracle, r_time, r_bits).

Each scenario runs ``FI``, one ``AS:<method>`` per method and ``U`` through
:func:`tools.experiment.run_experiment`; r_time and failures of a variant are counted in its own
triple (FI, variant, U), r_oracle against the optimal path on the true map.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from protocol.config import METHODS
from world.scenario import BUILTIN, Scenario, load_scenario

from .experiment import run_experiment, tables

SUITE_DIR = Path(__file__).resolve().parent.parent / "benchmarks" / "suite"
VARIANTS = tuple(f"AS:{m}" for m in METHODS)
FRAMEWORKS = ("FI", *VARIANTS, "U")


def suite_scenarios(folder: Path = SUITE_DIR) -> list[str]:
    """The suite's scenario sources: the built-ins, then every ``*.toml`` of ``folder``, sorted."""
    return [*BUILTIN, *(str(p) for p in sorted(folder.glob("*.toml")))]


def run_suite(
    sources: list[str],
    sims: int,
    seed: int = 0,
    jobs: int = 1,
    max_steps: int | None = None,
    route_len: int | None = None,
) -> list[dict[str, Any]]:
    """One experiment per scenario (``max_steps`` / ``route_len`` shorten episodes for a quick
    run); returns per scenario its name, wall time and the tables of every framework."""
    out = []
    for src in sources:
        scen: Scenario = load_scenario(src)
        if max_steps is not None:
            scen = scen.replace(max_steps=max_steps)
        if route_len is not None:
            scen = scen.replace(supporter_route=scen.supporter_route[:route_len])
        t0 = time.perf_counter()
        results = run_experiment(scen, sims, seed=seed, jobs=jobs, frameworks=FRAMEWORKS)
        tb = tables(results, FRAMEWORKS)
        tb.pop("rows")
        out.append(
            {
                "scenario": scen.name,
                "source": src,
                "sims": sims,
                "seconds": time.perf_counter() - t0,
                "frameworks": tb["frameworks"],
            }
        )
    return out


def format_suite(rows: list[dict[str, Any]]) -> str:
    """One line per scenario and framework: r_oracle, r_time, r_bits, reached, wall time."""
    head = (
        f"{'scenario':<16}{'variant':<12}{'r_oracle':>10}{'r_time':>9}{'r_bits':>9}{'reached':>9}"
    )
    lines = [head + f"{'seconds':>9}"]
    for r in rows:
        for i, f in enumerate(FRAMEWORKS):
            fw = r["frameworks"][f]
            bits = f"{fw['r_bits']:>9.3f}" if "r_bits" in fw else f"{'-':>9}"
            reached = f"{fw['reached']}/{r['sims']}"
            secs = f"{r['seconds']:>9.1f}" if i == 0 else ""
            name = r["scenario"] if i == 0 else ""
            lines.append(
                f"{name:<16}{f:<12}{fw['r_oracle']:>10.3f}{fw['r_time']:>9.3f}{bits}{reached:>9}{secs}"
            )
    return "\n".join(lines)
