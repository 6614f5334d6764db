"""Fuzzed scenario and map files through the real command line (issues 24 and 25).

Each example is one child process under an address-space cap (``RLIMIT_AS``) and a timeout
(:mod:`tests.fuzz_files`); the invariant: it runs (exit 0, 3 or 4) or prints one line and exits
1, never a traceback, never a blow-up or a hang. ``python -m tests.fuzz_files`` runs the same
cases by the hundred (the figures in docs/decisions.md).
"""

from __future__ import annotations

import random
import re
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests import fuzz_files

SETTINGS = settings(
    max_examples=10,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def _check(o: fuzz_files.Outcome) -> None:
    assert o.ok, f"{o.kind} (exit {o.code}, {o.seconds:.0f} s):\n{o.stderr[-2000:]}"


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1))
def test_fuzzed_scenario_files_run_or_fail_in_one_line(seed: int, tmp_path_factory) -> None:
    _check(fuzz_files.scenario_case(seed, tmp_path_factory.mktemp("scen")))


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1))
def test_fuzzed_map_files_run_or_fail_in_one_line(seed: int, tmp_path_factory) -> None:
    _check(fuzz_files.map_case(seed, tmp_path_factory.mktemp("map")))


# the classes the probes found, each once, through the same capped child
def _scenario(tmp: Path, old: str, new: str, base: str = fuzz_files.MAZE) -> Path:
    assert old in base
    p = tmp / "s.toml"
    p.write_text(base.replace(old, new))
    return p


@pytest.mark.parametrize(
    ("old", "new", "says"),
    [
        ("seed = 3", "seed = -3", "map.seed = -3 is outside [0, 9223372036854775807]"),
        ("size = 21", "size = 4000", "a 4000x4000 map is over the 2048x2048 cells a run may use"),
        ("sigma = 3.33", "sigma = 1e308", "encoder.sigma = 1e+308 is outside [0.001, 1e+06]"),
        ("a = 0.025", "a = 1e-12", "planner.a = 1e-12 must be > 2.21e-07 on a 21x21 map"),
        ("loops = 0.1", "loops = -5", "map.loops = -5 is outside [0, 1]"),
        ("loops = 0.1", "loops = 1e300", "map.loops = 1e+300 is outside [0, 1]"),
        ('codebook = "default"', 'codebook = "/dev/zero"', "over 1048576 bytes, not a codebook"),
    ],
)
def test_each_class_found_ends_in_one_line_naming_the_key(
    tmp_path: Path, old: str, new: str, says: str
) -> None:
    o = fuzz_files.run_capped(["run", "--scenario", str(_scenario(tmp_path, old, new))], tmp_path)
    assert (o.kind, o.code) == ("error", 1), o.stderr
    assert says in o.stderr


def test_realistic_generator_options_are_bounded(tmp_path: Path) -> None:
    for old, new, says in (
        ("clutter = 0.5", "clutter = 1e30", "map.clutter = 1e+30 is outside [0, 25]"),
        ("clutter = 0.5", "clutter = -1", "map.clutter = -1 is outside [0, 25]"),
        ("min_room = 7", "min_room = 99999", "map.min_room = 99999 is outside [4, 2048]"),
    ):
        p = _scenario(tmp_path, old, new, fuzz_files.REALISTIC)
        o = fuzz_files.run_capped(["run", "--scenario", str(p)], tmp_path)
        assert (o.kind, o.code) == ("error", 1) and says in o.stderr, o.stderr


def test_a_non_utf8_scenario_names_the_byte(tmp_path: Path) -> None:
    p = tmp_path / "s.toml"
    p.write_bytes(b'name = "\xff"\n' + fuzz_files.MAZE.split("\n", 1)[1].encode())
    o = fuzz_files.run_capped(["run", "--scenario", str(p)], tmp_path)
    assert (o.kind, o.code) == ("error", 1)
    assert "not UTF-8 text (byte 8 is 0xff)" in o.stderr


@pytest.mark.parametrize("depth", [9])
def test_a_yaml_alias_bomb_is_refused_before_it_expands(tmp_path: Path, depth: int) -> None:
    fuzz_files.write_map_case(random.Random(0), tmp_path)  # copies the fixtures
    p = tmp_path / "bomb.yaml"
    p.write_text(fuzz_files._alias_bomb(depth, "origin"))
    assert len(p.read_bytes()) < 700  # 9 levels of 9 aliases: 9**10 values if expanded
    o = fuzz_files.run_capped(
        ["scenario", "new", str(p), "--size", "8", "--out", "x.toml"], tmp_path
    )
    assert (o.kind, o.code) == ("error", 1), o.stderr
    assert "a YAML alias (*a0)" in o.stderr


def test_deep_yaml_nesting_is_refused(tmp_path: Path) -> None:
    fuzz_files.write_map_case(random.Random(0), tmp_path)
    p = tmp_path / "deep.yaml"
    p.write_text("image: lab.pgm\norigin: " + "[" * 5000 + "]" * 5000 + "\n")
    o = fuzz_files.run_capped(
        ["scenario", "new", str(p), "--size", "8", "--out", "x.toml"], tmp_path
    )
    assert (o.kind, o.code) == ("error", 1), o.stderr
    assert "nested deeper than 8 levels" in o.stderr


def test_every_key_set_to_every_extreme_value_loads_or_names_it(tmp_path: Path) -> None:
    """1,400 files, loaded and validated (not run) in one capped child: each gives a scenario or
    one ScenarioError line; before issue 24, 17 of them raised ValueError, MemoryError or
    OSError."""
    p = subprocess.run(
        [sys.executable, "-m", "tests.fuzz_files", "--sweep", "--scenarios", "0", "--maps", "0"]
        + ["--dir", str(tmp_path)],
        cwd=fuzz_files.REPO,
        capture_output=True,
        text=True,
        preexec_fn=fuzz_files._cap,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    last = p.stdout.strip().splitlines()[-1]
    assert re.fullmatch(r"scenario sweep: error \d+, valid \d+", last), p.stdout[-2000:]
