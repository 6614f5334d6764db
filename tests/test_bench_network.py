"""``benchmarks/network.py --quick`` runs end to end (figures are printed, never asserted)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parent.parent


def test_network_benchmark_quick() -> None:
    if not (ROOT / ".git").exists():
        pytest.skip("the benchmark compares with an earlier git revision: needs the repository")
    p = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "network.py"), "--quick"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    lines = p.stdout.splitlines()
    assert any(ln.strip().startswith("secure:") for ln in lines), p.stdout
    assert any("outage-tolerant lockstep:" in ln for ln in lines), p.stdout
    assert sum("to the next Move" in ln for ln in lines) == 2, p.stdout
