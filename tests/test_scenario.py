from __future__ import annotations

from pathlib import Path

import pytest

from world.episode import run_config
from world.errors import ScenarioError
from world.scenario import load_scenario

BASE = """
name = "t"
max_steps = 200
[map]
{map}
[seeker]
start = {start}
goal = [6, 6]
window = {swin}
[supporter]
start = [3, 3]
route = "{route}"
window = 7
[encoder]
codebook = "{codebook}"
"""


def write(tmp_path: Path, **kw: str) -> Path:
    fields = {
        "map": 'file = "m.npy"',
        "start": "[1, 1]",
        "swin": "3",
        "route": "RRDD",
        "codebook": "default",
    }
    fields.update(kw)
    p = tmp_path / "s.toml"
    p.write_text(BASE.format(**fields))
    return p


@pytest.fixture
def npy_map(tmp_path: Path) -> Path:
    import numpy as np

    grid = np.zeros((8, 8))
    grid[0, 0] = 1.0
    np.save(tmp_path / "m.npy", grid)
    return tmp_path


def test_builtins_carry_the_papers_parameters() -> None:
    r = load_scenario("realistic")
    assert (r.seeker_start, r.goal, r.seeker_window, r.supporter_window) == (
        (6, 29),
        (43, 25),
        5,
        7,
    )
    assert (r.t_max, r.sigma, r.a, r.epsilon, r.n_m) == (60, 10.0, 0.025, 0.501, 12)
    m = load_scenario("maze")
    assert (m.seeker_window, m.supporter_route[0], m.t_max, m.sigma) == (3, (5, 19), 49, 3.33)
    cfg = run_config(r, "as")
    assert cfg.shape == (64, 64) and cfg.codebook.index_bits == 4
    assert run_config(m, "as").shape == (30, 30)


def test_valid_file_scenario(npy_map: Path) -> None:
    s = load_scenario(write(npy_map))
    assert s.supporter_route == ((3, 3), (3, 4), (3, 5), (4, 5), (5, 5))
    run_config(s, "as")


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"start": "[9, 1]"}, "seeker.start"),
        ({"start": "[0, 0]"}, "infeasible"),
        ({"swin": "4"}, "seeker.window"),
        ({"swin": "9"}, "seeker.window"),
        ({"route": "RRX"}, "U, D, L, R"),
        ({"codebook": "nothere.json"}, "nothere.json"),
        ({"map": 'file = "missing.npy"'}, "missing.npy"),
        ({"map": 'generator = "caves"'}, "caves"),
        ({"start": "[1]"}, "seeker.start"),
    ],
)
def test_invalid_scenarios_name_the_field(npy_map: Path, kw: dict[str, str], message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        run_config(load_scenario(write(npy_map, **kw)), "as")


def test_route_off_the_map(npy_map: Path) -> None:
    with pytest.raises(ScenarioError, match="outside the 8x8 map"):
        run_config(load_scenario(write(npy_map, route="RRRRRRR")), "as")


def test_not_toml_and_unknown_name(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("name = ")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="neither a built-in"):
        load_scenario("no-such-scenario")


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            ("[encoder]", "[encoder]\nlamda0 = 0.004"),
            "unknown key encoder.lamda0: did you mean lambda0?",
        ),
        (("[planner]", "[planer]"), "unknown section [planer]: did you mean planner?"),
        (("[map]", "max_step = 5\n[map]"), "unknown key max_step: did you mean max_steps?"),
        (
            ("[encoder]", "[encoder]\nlambda0 = nan"),
            "encoder.lambda0 = nan must be a finite number",
        ),
        (("[planner]", "[planner]\na = inf"), "planner.a = inf must be a finite number"),
    ],
)
def test_typos_and_non_finite_numbers_are_errors(
    edit: tuple[str, str], message: str, tmp_path: Path
) -> None:
    text = (Path(__file__).parents[1] / "world" / "data" / "maze.toml").read_text()
    text = "\n".join(line for line in text.splitlines() if not line.startswith(("lambda0", "a =")))
    p = tmp_path / "typo.toml"
    p.write_text(text.replace(*edit, 1))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(p)
    assert message in str(exc.value) and str(p) in str(exc.value)
