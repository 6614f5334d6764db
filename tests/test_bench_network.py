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
    ratio = [ln for ln in lines if "outage-tolerant lockstep (open / before):" in ln]
    assert len(ratio) == 1 and "median of 2 rounds" in ratio[0] and "target" in ratio[0], p.stdout
    assert sum(ln.strip().startswith("round ") for ln in lines) == 2, p.stdout  # alternating
    assert "(before open secure)" in p.stdout and "(secure open before)" in p.stdout, p.stdout
    assert any("load average" in ln for ln in lines), p.stdout
    assert sum("to the next Move" in ln for ln in lines) == 2, p.stdout
