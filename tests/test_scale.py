"""benchmarks/scale.py --quick runs, prints its figures and writes the JSON fields (no timing asserted)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_scale_quick(tmp_path: Path) -> None:
    out = tmp_path / "scale.json"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "scale.py"), "--quick", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "64/32 step_ms_supporter" in proc.stdout and "peak RSS" in proc.stdout
    rows = json.loads(out.read_text())["sizes"]
    assert [r["size"] for r in rows] == [32, 64]
    for r in rows:
        assert r["step_ms_supporter"] > 0 and r["step_ms_after"] > 0
        assert 10 < r["peak_rss_mb"] < 4096  # a real commap run's RSS, in MB


def test_scaled_scenario_keeps_the_geometry() -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import scale
    finally:
        sys.path.pop(0)
    doc = scale.scaled_doc(128, 10)
    assert doc["map"]["size"] == 128 and doc["supporter"]["t_max"] == 60
    assert doc["supporter"]["start"] == [60, 10]  # (30, 5) · 128/64
    # start and goal moved at most a few cells from the scaled positions, onto free cells
    assert abs(doc["seeker"]["start"][0] - 12) + abs(doc["seeker"]["start"][1] - 58) < 12


def test_scaled_movingai_map_repeats_every_cell(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import scale
    finally:
        sys.path.pop(0)
    from world.mapsource import build_map
    from world.scenario import MapSpec

    src = tmp_path / "tiny.map"
    src.write_text("type octile\nheight 2\nwidth 3\nmap\n.@T\n..@\n")
    out = scale.scaled_movingai(str(src), 3, tmp_path / "tiny-x3.map")
    small = build_map(MapSpec(file=str(src)))
    big = build_map(MapSpec(file=str(out)))
    assert big.shape == (6, 9)
    assert (big == small.repeat(3, axis=0).repeat(3, axis=1)).all()
