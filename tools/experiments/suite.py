"""The map suite: every scenario of ``benchmarks/suite/`` plus the two built-ins, each encoder
method on the very same simulations, in one table (scenario × variant: r_oracle, r_time, r_bits).

Each scenario runs ``FI``, ``AS:paper``, ``AS:guarded`` (the candidate default) and ``U`` (or the
``frameworks`` given) through :func:`tools.experiments.experiment.run_experiment`; r_time and failures of a
variant are counted in its own triple (FI, variant, U), r_oracle against the optimal path on
the true map. :func:`criteria` checks issue 12's "what must hold" per scenario.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from protocol.config import CANDIDATE_METHOD, METHODS
from world.scenario import BUILTIN, Scenario, load_scenario

from .experiment import run_experiment, tables

SUITE_DIR = Path(__file__).resolve().parents[2] / "benchmarks" / "suite"
VARIANTS = tuple(f"AS:{m}" for m in METHODS)  # every method: --frameworks FI,AS:paper,...,U
FRAMEWORKS = ("FI", "AS:paper", f"AS:{CANDIDATE_METHOD}", "U")  # what the suite runs by default
# the built-ins' findings the default must keep: r_bits bounds (issue 12)
BITS_BOUND = {"realistic": 0.45, "maze": 0.65}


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
    frameworks: tuple[str, ...] = FRAMEWORKS,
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
        results = run_experiment(scen, sims, seed=seed, jobs=jobs, frameworks=frameworks)
        tb = tables(results, frameworks)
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


def _frameworks(rows: list[dict[str, Any]]) -> list[str]:
    return list(rows[0]["frameworks"]) if rows else list(FRAMEWORKS)


def format_suite(rows: list[dict[str, Any]]) -> str:
    """One line per scenario and framework: r_oracle, r_time, r_bits, reached, wall time."""
    head = (
        f"{'scenario':<16}{'variant':<12}{'r_oracle':>10}{'r_time':>9}{'r_bits':>9}{'reached':>9}"
    )
    lines = [head + f"{'seconds':>9}"]
    for r in rows:
        for i, f in enumerate(r["frameworks"]):
            fw = r["frameworks"][f]
            bits = f"{fw['r_bits']:>9.3f}" if "r_bits" in fw else f"{'-':>9}"
            reached = f"{fw['reached']}/{r['sims']}"
            secs = f"{r['seconds']:>9.1f}" if i == 0 else ""
            name = r["scenario"] if i == 0 else ""
            lines.append(
                f"{name:<16}{f:<12}{fw['r_oracle']:>10.3f}{fw['r_time']:>9.3f}{bits}{reached:>9}{secs}"
            )
    return "\n".join(lines)


def criteria(row: dict[str, Any], new: str = f"AS:{CANDIDATE_METHOD}") -> dict[str, bool]:
    """Issue 12's checks on one scenario's row: the new variant's r_oracle no higher than U's and
    the paper's, its r_bits no higher than the paper's; on a built-in also r_time FI < AS < U
    and the built-in's r_bits bound. Absent frameworks are not checked."""
    fw = row["frameworks"]
    out: dict[str, bool] = {}
    if new not in fw:
        return out
    g = fw[new]
    if "U" in fw:
        out["r_oracle <= U"] = g["r_oracle"] <= fw["U"]["r_oracle"]
    if "AS:paper" in fw and new != "AS:paper":
        out["r_oracle <= paper"] = g["r_oracle"] <= fw["AS:paper"]["r_oracle"]
        out["r_bits <= paper"] = g["r_bits"] <= fw["AS:paper"]["r_bits"]
    if row["scenario"] in BITS_BOUND:
        out["FI < AS < U (r_time)"] = fw["FI"]["r_time"] < g["r_time"] < fw["U"]["r_time"]
        out[f"r_bits <= {BITS_BOUND[row['scenario']]}"] = g["r_bits"] <= BITS_BOUND[row["scenario"]]
    return out


def markdown_suite(rows: list[dict[str, Any]]) -> str:
    """The suite as a README table (scenario × variant: r_oracle, r_bits, r_time; wall time) and
    whether issue 12's checks hold on each scenario."""
    fws = _frameworks(rows)
    ases = [f for f in fws if f.startswith("AS")]
    cols = [f"r_oracle {f}" for f in fws] + [f"r_bits {f}" for f in ases]
    cols += [f"r_time {f}" for f in fws] + ["wall s", "checks failed"]
    lines = ["| scenario | sims | " + " | ".join(cols) + " |", "|---" * (len(cols) + 2) + "|"]
    for r in rows:
        fw = r["frameworks"]
        cells = [f"{fw[f]['r_oracle']:.3f}" for f in fws] + [f"{fw[f]['r_bits']:.3f}" for f in ases]
        cells += [f"{fw[f]['r_time']:.3f}" for f in fws] + [f"{r['seconds']:.0f}"]
        failed = [k for k, ok in criteria(r).items() if not ok]
        cells.append(", ".join(failed) or "none")
        lines.append(f"| {r['scenario']} | {r['sims']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
