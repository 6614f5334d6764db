"""Experiment throughput against an older commit, measured in the same run.

The older commit (default ``26da110``, the code before issue 10) is checked out into a temporary
git worktree; ``commap experiment`` then runs there and here (same ``--sims``, ``--jobs``, seed),
alternating, so a slow spell of the shared machine hits both. Prints simulations per second, the
CPU seconds of each (the children's user+system time, less sensitive to other load), the
speed-up, the 500-run time it implies, and whether the two gave the same rows (they must,
wherever the solver did not move a choice).

    python benchmarks/experiment_speedup.py [--baseline 26da110] [--scenarios realistic,maze]
                                            [--sims 40] [--jobs 2] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RUN = "import sys; from tools.cli import main; sys.argv[0] = 'commap'; sys.exit(main())"


def _experiment(
    code: Path, scenario: str, sims: int, jobs: int, out: Path
) -> tuple[float, float, list]:
    """One ``commap experiment`` with ``code`` on PYTHONPATH: (wall s, CPU s, rows)."""
    env = {**os.environ, "PYTHONPATH": str(code)}
    cmd = [sys.executable, "-c", RUN, "experiment", "--scenario", scenario]
    cmd += ["--sims", str(sims), "--jobs", str(jobs), "--json", str(out)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=code, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode:
        raise SystemExit(f"experiment_speedup: {code}: commap experiment failed:\n{proc.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, json.loads(out.read_text())["rows"]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--baseline", default="26da110", help="the older commit (git rev)")
    p.add_argument("--scenarios", default="realistic,maze")
    p.add_argument("--sims", type=int, default=40)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument(
        "--quick", action="store_true", help="realistic and maze, 1 simulation, 1 job (tests)"
    )
    args = p.parse_args(argv)
    if args.quick:
        args.scenarios, args.sims, args.jobs = "realistic,maze", 1, 1
    if not (ROOT / ".git").exists():
        raise SystemExit(f"experiment_speedup: {ROOT} is not a git checkout; run it from a clone")
    with tempfile.TemporaryDirectory(prefix="commap-baseline-") as tmp:
        old = Path(tmp) / "old"
        add = subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), args.baseline],
            capture_output=True,
            text=True,
            check=False,
        )
        if add.returncode:
            raise SystemExit(
                f"experiment_speedup: cannot check out {args.baseline!r}: {add.stderr.strip()}"
            )
        try:
            for i, scenario in enumerate(args.scenarios.split(",")):
                # one output file per run: the experiment refuses to replace one
                old_wall, old_cpu, old_rows = _experiment(
                    old, scenario, args.sims, args.jobs, Path(tmp) / f"old-{i}.json"
                )
                new_wall, new_cpu, new_rows = _experiment(
                    ROOT, scenario, args.sims, args.jobs, Path(tmp) / f"new-{i}.json"
                )
                same = sum(a == b for a, b in zip(old_rows, new_rows, strict=True))
                print(f"{scenario}: {args.sims} simulations, {args.jobs} jobs")
                for label, wall, cpu in (
                    (f"baseline {args.baseline}", old_wall, old_cpu),
                    ("this tree", new_wall, new_cpu),
                ):
                    rate = args.sims / wall
                    print(
                        f"  {label:18s} {rate:6.3f} sims/s  {wall:7.1f} s wall  {cpu:7.1f} s CPU"
                        f"  -> 500 runs ≈ {500 / rate / 60:.1f} min"
                    )
                print(
                    f"  speed-up: {old_wall / new_wall:.2f}x wall, {old_cpu / new_cpu:.2f}x CPU;"
                    f" identical rows {same}/{len(new_rows)}"
                )
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)],
                capture_output=True,
                check=False,
            )


if __name__ == "__main__":
    main()
