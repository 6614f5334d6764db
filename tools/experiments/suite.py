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

from .experiment import ratio_or_dash, run_experiment, tables, unfinished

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


def _cell(r: dict[str, Any], f: str, key: str, width: int) -> str:
    """A ratio of ``r``'s framework ``f``, or ``-`` when it would be over an unfinished run."""
    v = ratio_or_dash(r["frameworks"], key, f, r["sims"], ("FI", f, "U"))
    return f"{'-':>{width}}" if v is None else f"{v:>{width}.3f}"


def short_runs(rows: list[dict[str, Any]]) -> int:
    return sum(unfinished(fw, r["sims"]) for r in rows for fw in r["frameworks"].values())


SUITE_LEGEND = """\
r_oracle: mean of cost / the optimal path's cost on the true map (>= 1); r_time: mean of cost /
the lowest cost of (FI, variant, U) in that simulation; r_bits: mean of the variant's Σ n_θ /
FI's; reached: simulations that reached the goal, of all; seconds: the scenario's wall time."""


def format_suite(rows: list[dict[str, Any]]) -> str:
    """One line per scenario and framework: r_oracle, r_time, r_bits, reached, wall time; then
    what the columns mean. A ratio over a run that did not reach the goal is ``-``."""
    head = (
        f"{'scenario':<16}{'variant':<12}{'r_oracle':>10}{'r_time':>9}{'r_bits':>9}{'reached':>9}"
    )
    lines = [head + f"{'seconds':>9}"]
    for r in rows:
        for i, f in enumerate(r["frameworks"]):
            fw = r["frameworks"][f]
            bits = _cell(r, f, "r_bits", 9) if "r_bits" in fw else f"{'-':>9}"
            reached = f"{fw['reached']}/{r['sims']}"
            secs = f"{r['seconds']:>9.1f}" if i == 0 else ""
            name = r["scenario"] if i == 0 else ""
            lines.append(
                f"{name:<16}{f:<12}{_cell(r, f, 'r_oracle', 10)}{_cell(r, f, 'r_time', 9)}{bits}"
                f"{reached:>9}{secs}"
            )
    if short_runs(rows):
        lines.append(
            f"-: not computed: {short_runs(rows)} runs did not reach the goal (the step cap; "
            "--quick stops at 60 steps), and a cost that stops short of the goal is no path's "
            "cost: no ratio is made over such a run"
        )
    return "\n".join([*lines, "", SUITE_LEGEND])


def criteria(row: dict[str, Any], new: str = f"AS:{CANDIDATE_METHOD}") -> dict[str, bool]:
    """Issue 12's checks on one scenario's row: the new variant's r_oracle no higher than U's and
    the paper's, its r_bits no higher than the paper's; on a built-in also r_time FI < AS < U
    and the built-in's r_bits bound. Absent frameworks are not checked."""
    fw = row["frameworks"]
    out: dict[str, bool] = {}
    if new not in fw or any(unfinished(f, row.get("sims", 0)) for f in fw.values()):
        return out  # nothing is checked over runs that stopped short of the goal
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

        def cell(f: str, key: str, r: dict[str, Any] = r) -> str:
            return _cell(r, f, key, 0).strip()

        cells = [cell(f, "r_oracle") for f in fws] + [cell(f, "r_bits") for f in ases]
        cells += [cell(f, "r_time") for f in fws] + [f"{r['seconds']:.0f}"]
        failed = [k for k, ok in criteria(r).items() if not ok]
        short = any(unfinished(f, r["sims"]) for f in r["frameworks"].values())
        cells.append("not checked (unfinished runs)" if short else ", ".join(failed) or "none")
        lines.append(f"| {r['scenario']} | {r['sims']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
