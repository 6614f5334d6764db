"""Teams in one process (docs/protocol.md, "Teams"): K Supporters, M Seekers, one link each.

A pair is the K = M = 1 case of the same code: the single-table scenario and its one-robot
arrays give the same bytes. Every link obeys the n_θ law as the decoding side counts it; every
Supporter's mirror of a Seeker has that Seeker's structure (fixed cells, known cells) exactly,
and its rows too when it could evaluate every other Supporter's row.
"""

from __future__ import annotations

import tomllib
from typing import Any

import numpy as np
import pytest

from tools.experiments.inprocess import InProcessRobots, run_episode
from world.episode import Episode, Window, lockstep, run_config
from world.errors import ScenarioError
from world.scenario import Scenario, load_scenario, scenario_from_dict

from .procs import SMALL_SCENARIO, TEAM_SCENARIO


def _scen(text: str) -> Scenario:
    return scenario_from_dict(tomllib.loads(text), "team.toml")


@pytest.fixture(scope="module")
def team() -> Scenario:
    return _scen(TEAM_SCENARIO)


def test_a_team_scenario_names_every_robot(team: Scenario) -> None:
    assert team.team and len(team.seekers) == 2 and len(team.routes) == 3
    assert team.seekers[1].start == (19, 1) and team.seekers[1].goal == (1, 19)
    assert [len(r) for r in team.routes] == [17, 17, 9]
    assert team.routes[1][:2] == ((15, 3), (15, 4))
    cfg = run_config(team, "as")
    assert cfg.helpers(8) == (0, 1, 2) and cfg.helpers(9) == (0, 1) and cfg.helpers(17) == ()
    assert run_config(team, "u").helpers(0) == ()
    assert not _scen(SMALL_SCENARIO).team


def test_arrays_of_one_robot_are_the_pair() -> None:
    """``[[seeker]]`` / ``[[supporter]]`` with one table each: the pair, byte for byte."""
    arrays = SMALL_SCENARIO.replace("[seeker]", "[[seeker]]").replace(
        "[supporter]", "[[supporter]]"
    )
    pair, same = _scen(SMALL_SCENARIO), _scen(arrays)
    assert same == pair and not same.team
    a, b = run_episode(pair, "as"), run_episode(same, "as")
    assert a.payloads == b.payloads and a.trail == b.trail
    assert list(a.links) == [(0, 0)] and a.links[(0, 0)].paper_bits == a.paper_bits
    assert a.seekers[0].trail is a.trail and a.seekers[0].cost == a.cost


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (("goal = [1, 19]", "goal = [1, 19]\nspeed = 2"), "unknown key seeker[1].speed"),
        (
            ('route = "RRRRRRRR"\nwindow = 7', 'route = "RRRRRRRR"\nwindow = 5'),
            "supporter[2].window = 5",
        ),
        (("start = [19, 1]", "start = [0, 0]"), "seeker[1].start [0, 0] is on an infeasible cell"),
        (
            (
                'start = [3, 3]\nroute = "RRRRRRRR"',
                'start = [3, 3]\nroute = "RRRRRRRRRRRRRRRRRRRR"',
            ),
            "supporter[2] route cell",
        ),
    ],
)
def test_a_bad_robot_is_named_by_index(edit: tuple[str, str], needle: str) -> None:
    text = TEAM_SCENARIO.replace(*edit)
    assert text != TEAM_SCENARIO
    with pytest.raises(ScenarioError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        run_config(_scen(text), "as")


def _rows(k: Any) -> list[tuple[tuple[int, ...], int]]:
    r = k.rows
    return [
        (tuple(int(c) for c in r.cells[r.ptr[n] : r.ptr[n + 1]]), int(r.levels[n]))
        for n in range(len(r))
    ]


def _subsequence(part: list[Any], whole: list[Any]) -> bool:
    it = iter(whole)
    return all(any(x == y for y in it) for x in part)


def _watched(scen: Scenario, mode: str, share: bool = True) -> tuple[Episode, list[dict[str, Any]]]:
    """The episode, and after every tick each Supporter's mirrors against the Seekers."""
    cfg = run_config(scen, mode)
    robots = InProcessRobots(cfg, share)
    checks: list[dict[str, Any]] = []
    step = robots.step

    def watched(tick: int, seekers: dict[int, Window], sups: dict[int, Window], ahead: Any) -> Any:
        ex = step(tick, seekers, sups, ahead)
        for j in sups:
            sup = robots.supporters[j]
            for i in seekers:
                mine, theirs = sup.links[i].mirror, robots.seekers[i].knowledge
                checks.append(
                    {
                        "known": np.array_equal(mine.known, theirs.known),
                        "fixed": np.array_equal(mine.fixed, theirs.fixed),
                        "rows": _subsequence(_rows(mine), _rows(theirs)),
                        "left_out": len(_rows(theirs)) - len(_rows(mine)),
                        "opaque": sup.opaque_rows,
                    }
                )
        return ex

    robots.step = watched  # type: ignore[method-assign]
    return lockstep(scen, cfg, robots), checks


@pytest.mark.parametrize("mode", ["as", "fi"])
def test_every_mirror_has_its_seekers_structure(team: Scenario, mode: str) -> None:
    ep, checks = _watched(team, mode)
    assert ep.reached and checks
    assert all(c["known"] and c["fixed"] for c in checks)
    # the rows are the Seeker's, in its order, but for the other Supporters' rows over cells
    # this Supporter never sensed (it cannot evaluate those; it only marks what they describe)
    assert all(c["rows"] for c in checks)
    assert any(c["left_out"] for c in checks)
    assert all(c["left_out"] <= c["opaque"] for c in checks)


def test_team_runs_are_deterministic(team: Scenario) -> None:
    """Twice, with one shared decoder cache and with one per robot (as processes run it)."""
    a, b = _watched(team, "as", True)[0], _watched(team, "as", False)[0]
    assert a.payloads == b.payloads and [r.trail for r in a.seekers] == [r.trail for r in b.seekers]
    assert {k: v.thetas for k, v in a.links.items()} == {k: v.thetas for k, v in b.links.items()}


def test_every_link_obeys_the_law(team: Scenario, monkeypatch: pytest.MonkeyPatch) -> None:
    """What each Supporter says it sent to each Seeker is what that Seeker's decoding counts:
    per link, Σ n_θ and the padded payload bytes; the totals are the links' sums."""
    from supporter.agent import SupporterAgent

    said: dict[tuple[int, int], list[int]] = {}
    real = SupporterAgent.on_path

    def spy(self: SupporterAgent, payload: bytes, seeker: int = 0) -> Any:
        sent = real(self, payload, seeker)
        said.setdefault((self.index, seeker), []).append(sent.bits)
        assert len(sent.payload) == -(-sent.bits // 8)
        return sent

    monkeypatch.setattr(SupporterAgent, "on_path", spy)
    ep = run_episode(team, "as")
    assert set(said) == set(ep.links) == {(j, i) for j in range(3) for i in range(2)}
    for link, bits in said.items():
        assert sum(bits) == ep.links[link].paper_bits
        assert len(bits) == ep.links[link].messages == len(ep.links[link].thetas)
    assert ep.links[(2, 0)].messages == 9  # its route ends after 9 ticks
    assert sum(v.paper_bits for v in ep.links.values()) == ep.paper_bits
    assert sum(v.payload_bytes for v in ep.links.values()) == ep.payload_bytes


def test_seekers_plan_alone_and_may_share_a_cell(team: Scenario) -> None:
    """Without Supporters each Seeker of a team moves exactly as it would alone (Seekers know
    nothing of each other); two Seekers with the same start and goal share every cell."""
    ep = run_episode(team, "u")
    for i, s in enumerate(team.seekers):
        alone = team.replace(seeker_start=s.start, goal=s.goal, more_seekers=(), more_routes=())
        assert run_episode(alone, "u").trail == ep.seekers[i].trail
    twins = team.replace(more_seekers=(team.seekers[0],))
    got = run_episode(twins, "fi")
    assert got.seekers[0].trail == got.seekers[1].trail
    assert got.cost == pytest.approx(2 * got.seekers[0].cost)


def test_the_team_is_done_when_every_seeker_is(team: Scenario) -> None:
    ep = run_episode(team, "fi")
    assert ep.reached and ep.steps == max(r.steps for r in ep.seekers)
    assert all(r.trail[-1] == s.goal for r, s in zip(ep.seekers, team.seekers, strict=True))
    assert ep.cost == pytest.approx(sum(r.cost for r in ep.seekers))
    assert ep.oracle_cost == pytest.approx(sum(r.oracle_cost for r in ep.seekers))
    short = team.replace(max_steps=20)
    capped = run_episode(short, "fi")
    assert not capped.reached and capped.steps == 20


def test_the_builtin_team_loads() -> None:
    scen = load_scenario("team")
    assert len(scen.seekers) == 2 and len(scen.routes) == 3
    run_config(scen, "as")


def test_team_sizes_share_their_simulations() -> None:
    """The K = M = 1 row is the pair's experiment; adding a Supporter changes only what it
    brings (U, which has none, is the same for every K); Seeker 1 is drawn apart."""
    from tools.experiments.experiment import run_experiment, tables, variant
    from tools.experiments.teams import team_table, with_team

    maze = load_scenario("maze").replace(max_steps=80)
    assert with_team(maze, 1, 1) == maze
    two, _ = variant(with_team(maze, 2, 2), 0, 1)
    pair, _ = variant(maze, 0, 1)
    assert two.seekers[0] == pair.seekers[0] and two.routes[0] == pair.routes[0]
    assert len(two.routes) == len(two.seekers) == 2 and two.seekers[1] != two.seekers[0]
    rows = team_table(maze, 2, sizes=((1, 1), (2, 1)))
    ref = tables(run_experiment(maze, 2))["frameworks"]
    for f in ("FI", "AS", "U"):
        assert rows[0][f]["r_oracle"] == ref[f]["r_oracle"]
    same = ("r_oracle", "reached", "bits")  # r_time and failures are relative to the others
    assert [rows[1]["U"][k] for k in same] == [rows[0]["U"][k] for k in same]
    assert rows[1]["AS"]["bits"] > rows[0]["AS"]["bits"]  # a second link carries bits
    with pytest.raises(ScenarioError, match="varies between simulations"):
        with_team(load_scenario("team"), 2, 1)
