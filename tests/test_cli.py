from __future__ import annotations

import argparse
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


# ---- the command line itself ------------------------------------------------------------------


def test_help_imports_no_heavy_module() -> None:
    code = (
        "import sys\nfrom tools.cli import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "heavy = [m for m in ('numpy', 'scipy', 'zenoh', 'matplotlib', 'mcap', 'seeker.agent')"
        " if m in sys.modules]\nprint('HEAVY', heavy)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert "HEAVY []" in r.stdout, r.stdout[-300:] + r.stderr
    assert "fi  Fully-Informed" in r.stdout and "examples:" in r.stdout and "64" in r.stdout


def test_version_and_every_option_has_help() -> None:
    from tools.cli import build_parser

    r = commap("--version")
    assert r.returncode == 0 and r.stdout.startswith("commap ")
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    undocumented = [
        f"{name} {'/'.join(a.option_strings) or a.dest}"
        for name, p in sub.choices.items()
        for a in p._actions
        if not a.help
    ]
    assert not undocumented
    r = commap("experiment", "--help")
    assert "(default: 500)" in r.stdout and "Uninformed" in r.stdout


def test_usage_errors_exit_64_in_one_line(tmp_path: Path) -> None:
    for args, why in [
        (["run", "--mode", "x"], "invalid choice"),
        (["experiment", "--sims", "0"], "--sims 0"),
        (["sweep", "--lambdas", "a,b"], "comma-separated"),
        (["cat", str(tmp_path / "x.mcap"), "--ticks", "x"], "--ticks"),  # before the file
    ]:
        r = commap(*args)
        assert r.returncode == 64, (args, r.stderr)
        assert why in r.stderr and "Traceback" not in r.stderr


def test_outputs_are_checked_before_the_work(tmp_path: Path) -> None:
    taken = tmp_path / "taken.json"
    taken.write_text("{}")
    r = commap("experiment", "--scenario", "maze", "--sims", "400", "--json", str(taken))
    assert r.returncode == 64 and "exists" in r.stderr and "--force" in r.stderr
    assert taken.read_text() == "{}" and "simulations" not in r.stdout  # refused, not computed
    r = commap("run", "--scenario", "maze", "--json", str(tmp_path))
    assert r.returncode == 64 and "is a directory" in r.stderr
    r = commap("render", "x.mcap", "--out", str(taken))
    assert r.returncode == 64 and "not a directory" in r.stderr


def test_a_closed_pipe_ends_quietly() -> None:
    r = subprocess.run(
        f"{sys.executable} -m tools.cli run --scenario maze --mode fi | head -c 10",
        shell=True,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert "Traceback" not in r.stderr and "BrokenPipe" not in r.stderr, r.stderr


def test_run_ids_are_unique() -> None:
    from tools.cliutil import new_run_id

    ids = {new_run_id("demo") for _ in range(200)}
    assert len(ids) == 200 and all(len(i) <= 64 for i in ids)


def test_a_recording_or_figure_is_never_written_over(tmp_path: Path) -> None:
    rec = tmp_path / "run.mcap"
    rec.write_bytes(b"an earlier run")
    r = commap("world", "--scenario", "maze", "--record", str(rec), "--join-timeout", "1")
    assert r.returncode == 64 and "exists" in r.stderr and "--force" in r.stderr
    assert rec.read_bytes() == b"an earlier run"
    (tmp_path / "maze-experiment.png").write_bytes(b"a figure")
    r = commap("experiment", "--scenario", "maze", "--sims", "3", "--plot", str(tmp_path))
    assert r.returncode == 64 and "maze-experiment.png exists" in r.stderr
