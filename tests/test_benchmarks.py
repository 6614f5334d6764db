"""Every script under benchmarks/ runs in its ``--quick`` mode: exit 0 and its figures printed.

No assertion on time (the machine is shared); the point is that a benchmark cannot rot. A new
benchmark adds one line to ``BENCHMARKS``; ``test_every_benchmark_is_listed`` fails until it does.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from .js_tools import node_ready

ROOT = Path(__file__).resolve().parent.parent

# script, extra arguments, a pattern every figure line of its output must show
BENCHMARKS: list[tuple[str, tuple[str, ...], str]] = [
    ("encoder_step.py", (), r"speed-up: [0-9.]+x\s+same θ chosen on (\d+)/\1 ticks"),
    ("distributed_overhead.py", (), r"distributed \(default\):\s+[0-9.]+ ms\s+added"),
    (
        "experiment_speedup.py",
        (),
        r"(?s)realistic: .*speed-up: [0-9.]+x.*maze: .*speed-up: [0-9.]+x",
    ),
    ("route_step.py", (), r"route [0-9.]+ ms per step: [0-9.]+x.*guarded [0-9.]+ ms per step"),
    ("scout_step.py", (), r"fixed route [0-9.]+ ms, scout route [0-9.]+ ms per step: [0-9.]+x"),
    ("suite.py", (), r"suite: \d+ scenarios, \d+ simulations each"),
    ("team_tick.py", (), r"(?s)in-process:\s+K=1: .*K=3: .*distributed:\s+K=1: .*K=3: "),
    (
        "first_run.py",
        (),
        r"(?s)first run: first line after [0-9.]+ s.*first run / warm run: [0-9.]+x wall, [0-9.]+x CPU",
    ),
    ("supporter_view.py", (), r"(?s)realistic\s+3\s+[0-3]\s+[0-9.]+ \(lowest.*maze\s+3\s+[0-3]\s+"),
    ("foxglove_live.py", (), r"serving cost: [+-][0-9.]+ % per tick"),
]


def test_every_benchmark_is_listed() -> None:
    scripts = sorted(p.name for p in (ROOT / "benchmarks").glob("*.py"))
    listed = sorted(name for name, _, _ in BENCHMARKS)
    # these two run their quick mode in a test of their own, which checks more of their output
    own = {"scale.py": "test_scale.py", "network.py": "test_bench_network.py"}
    assert all((ROOT / "tests" / t).exists() for t in own.values())
    assert [s for s in scripts if s not in listed and s not in own] == []


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize(("script", "extra", "pattern"), BENCHMARKS, ids=[b[0] for b in BENCHMARKS])
def test_quick_mode_runs_and_prints_its_figures(
    script: str, extra: tuple[str, ...], pattern: str
) -> None:
    path = ROOT / "benchmarks" / script
    if script == "foxglove_live.py" and (why := node_ready()):
        pytest.skip(why)  # its client is Foxglove's TypeScript one
    if not path.exists():
        pytest.fail(f"{script} is listed but missing")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, str(path), "--quick", *extra],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert re.search(pattern, proc.stdout), proc.stdout
