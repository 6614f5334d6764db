from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path


def commap(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tools.cli", *args], capture_output=True, text=True, timeout=300
    )


def test_run_prints_summary_and_json(tmp_path: Path) -> None:
    out = tmp_path / "ep.json"
    r = commap("run", "--scenario", "maze", "--mode", "fi", "--json", str(out))
    assert r.returncode == 0, r.stderr
    assert "reached the goal" in r.stdout and "paper bits" in r.stdout
    ep = json.loads(out.read_text())
    assert ep["reached"] and ep["paper_bits"] % 12 == 0 and ep["payload_bytes"] > 0


def test_bad_scenario_is_one_line_error(tmp_path: Path) -> None:
    r = commap("run", "--scenario", str(tmp_path / "nope.toml"))
    assert r.returncode == 1
    assert "nope.toml" in r.stderr and "Traceback" not in r.stderr


def test_experiment_writes_tables(tmp_path: Path) -> None:
    js, cs = tmp_path / "t.json", tmp_path / "t.csv"
    r = commap(
        "experiment",
        "--scenario",
        "maze",
        "--sims",
        "2",
        "--jobs",
        "1",
        "--json",
        str(js),
        "--csv",
        str(cs),
    )
    assert r.returncode == 0, r.stderr
    assert "r_bits" in r.stdout and "failures" in r.stdout
    tb = json.loads(js.read_text())
    assert set(tb["frameworks"]) == {"FI", "AS", "U"} and len(tb["rows"]) == 2
    assert {"failures", "neutral", "r_time", "reached", "paper_bits", "payload_bytes"} <= set(
        tb["frameworks"]["FI"]
    )
    assert "r_bits" in tb["frameworks"]["AS"] and "oracle" in tb
    assert len(cs.read_text().splitlines()) == 3
