"""The scout route (issue 22): the shared policy, the fly message, the world's check, the runs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from protocol import control
from protocol.errors import DecodeError
from protocol.scout import Scout, aim, fly, next_cell, reachable
from protocol.window import window_cells
from supporter.node import SupporterNode
from tools.experiments.experiment import parse_frameworks, simulate
from tools.experiments.inprocess import InProcessRobots, run_episode
from tools.recording.grouping import supporter_cells, ticks
from tools.recording.info import info
from tools.recording.model import open_recording
from tools.recording.replay import verify
from tools.runtime.net import free_port
from world.episode import lockstep, run_config
from world.errors import ScenarioError
from world.flight import Flight
from world.mapsource import build_map
from world.scenario import load_scenario

from .procs import SMALL_SCENARIO, Procs
from .recording_helpers import REPORTS, RUN, make_recording, rewrite

SHAPE = (10, 10)


def _mask(cells: list[tuple[int, int]]) -> np.ndarray:
    m = np.zeros(SHAPE[0] * SHAPE[1], dtype=bool)
    for r, c in cells:
        m[r * SHAPE[1] + c] = True
    return m


def test_aim_is_the_first_cell_neither_robot_sensed_plus_the_lead() -> None:
    path = [(0, c) for c in range(10)]  # the Seeker at (0, 0), heading right
    known = _mask([(0, 0), (0, 1), (0, 2)])
    sensed = _mask([(0, 3), (0, 4)])
    assert aim(path, known, sensed, SHAPE, 0) == (0, 5)
    assert aim(path, known, sensed, SHAPE, 3) == (0, 8)
    assert aim(path, known, sensed, SHAPE, 9) == (0, 9)  # no further than the path's end
    everything = _mask(path)
    assert aim(path, everything, sensed, SHAPE, 3) == (0, 9)  # nothing open: the path's end
    claimed = _mask([(0, 5), (0, 6)])  # a team: a lower supporter covers these
    assert aim(path, known, sensed, SHAPE, 0, claimed) == (0, 7)
    assert aim([(4, 4)], known, sensed, SHAPE, 3) == (4, 4)  # at the goal: stay


def test_fly_obeys_the_motion_model() -> None:
    assert fly((0, 0), (3, 1), 1) == (1, 0)  # the longer axis first
    assert fly((0, 0), (3, 1), 2) == (2, 0)
    assert fly((0, 0), (1, 1), 1) == (1, 0)  # rows on a tie
    assert fly((0, 0), (3, 1), 9) == (3, 1)  # stops at the aim
    assert fly((5, 5), (5, 5), 3) == (5, 5)
    for speed in (1, 2, 5):
        for target in ((9, 0), (0, 9), (7, 3)):
            assert reachable((4, 4), fly((4, 4), target, speed), speed, SHAPE)
    assert not reachable((4, 4), (4, 6), 1, SHAPE) and reachable((4, 4), (4, 6), 2, SHAPE)
    assert not reachable((0, 0), (-1, 0), 3, SHAPE)


def test_scout_tracks_its_windows() -> None:
    s = Scout(SHAPE, 3, 1, [(5, 5)])
    assert s.sensed.sum() == 9
    nxt = s.advance([(0, 5), (1, 5), (2, 5), (3, 5)], _mask([(0, 5)]))
    assert nxt == (4, 5) and s.positions == [(5, 5), (4, 5)]
    assert s.sensed.sum() == 12  # one new row of three
    assert next_cell((5, 5), [(0, 5), (1, 5)], _mask([]), s.sensed, SHAPE, 3, 1) == (4, 5)


def _small(tmp_path: Path, **supporter: object) -> Path:
    extra = "".join(f"{k} = {v!r}\n".replace("'", '"') for k, v in supporter.items())
    text = SMALL_SCENARIO.replace('route = "DDDDDDDDRRRRRRRR"\n', extra)
    p = tmp_path / "scout.toml"
    p.write_text(text)
    return p


def test_scenario_keys(tmp_path: Path) -> None:
    scen = load_scenario(_small(tmp_path, route="scout", t_max=12, speed=2))
    assert (scen.route, scen.speed, scen.t_max) == ("scout", 2, 12)
    assert set(scen.supporter_route) == {(5, 10)}
    cfg = run_config(scen, "as")
    assert (cfg.route, cfg.speed, cfg.t_max) == ("scout", 2, 12)
    with pytest.raises(ScenarioError, match="t_max is required"):
        load_scenario(_small(tmp_path, route="scout"))
    with pytest.raises(ScenarioError, match="speed = 2 applies to route"):
        run_config(load_scenario(_small(tmp_path, route="DDDD", speed=2)), "as")
    with pytest.raises(ScenarioError, match="speed = 0"):
        run_config(load_scenario(_small(tmp_path, route="scout", t_max=5, speed=0)), "as")
    fixed = load_scenario("maze")
    assert fixed.route == "fixed" and fixed.scouting().t_max == fixed.t_max
    assert fixed.scouting().supporter_route[0] == fixed.supporter_route[0]


def _agents_agree(scen_path: Path, mode: str) -> None:
    scen = load_scenario(scen_path)
    cfg = run_config(scen, mode)
    robots = InProcessRobots(cfg)
    ep = lockstep(scen, cfg, robots)
    assert robots.supporter is not None and robots.supporter.scout is not None
    chosen = robots.supporter.scout.positions
    computed = robots.seeker.model.supporter  # the Seeker's own computation: nothing was sent
    assert computed == chosen[: len(computed)]
    assert ep.supporter_trail == chosen[: len(ep.supporter_trail)]
    assert ep.flies == min(ep.messages, cfg.t_max - 1) and ep.fly_bytes > 0
    moved = sum(a != b for a, b in zip(chosen, chosen[1:], strict=False))
    assert moved > 0  # it does fly, not hover
    assert all(
        reachable(a, b, cfg.speed, cfg.shape) for a, b in zip(chosen, chosen[1:], strict=False)
    )


@pytest.mark.parametrize("mode", ["as", "fi"])
def test_both_robots_compute_the_same_route(tmp_path: Path, mode: str) -> None:
    _agents_agree(_small(tmp_path, route="scout", t_max=40, speed=2), mode)


def test_the_scout_goes_where_the_seeker_goes(tmp_path: Path) -> None:
    """Every tick but the first few its window holds a cell of the Seeker's path ahead."""
    scen = load_scenario(_small(tmp_path, route="scout", t_max=30))
    ep = run_episode(scen, "as")
    ref = run_episode(load_scenario(_fixed(tmp_path)), "as")
    near = sum(
        min(abs(b[0] - a[0]) + abs(b[1] - a[1]) for a in ep.trail[t : t + 12]) <= 3
        for t, b in enumerate(ep.supporter_trail)
    )
    assert near >= len(ep.supporter_trail) // 2
    assert ep.supporter_trail != ref.supporter_trail[: len(ep.supporter_trail)]


def _fixed(tmp_path: Path) -> Path:
    p = tmp_path / "fixed.toml"
    p.write_text(SMALL_SCENARIO)
    return p


def test_the_world_checks_each_fly(tmp_path: Path) -> None:
    cfg = run_config(load_scenario(_small(tmp_path, route="scout", t_max=10)), "as")
    f = Flight(cfg)
    with pytest.raises(DecodeError, match="cannot fly from \\[5, 10\\] to \\[5, 12\\]"):
        f.check(0, control.encode(control.Fly(1, (5, 12))))
    with pytest.raises(DecodeError, match="expected the Supporter's fly to tick 1"):
        f.check(0, control.encode(control.Fly(2, (5, 11))))
    with pytest.raises(DecodeError, match="expected the Supporter's fly"):
        f.check(0, control.encode(control.Move(1, 0)))
    assert f.accept(0, control.encode(control.Fly(1, (5, 11)))) == (5, 11)
    with pytest.raises(DecodeError, match="second fly"):
        f.accept(0, control.encode(control.Fly(1, (5, 11))))
    assert f.at(1) == (5, 11) and f.flies == 1


def test_a_lying_world_is_named(tmp_path: Path) -> None:
    """The Supporter refuses a Sense at a cell the scout route did not choose."""
    cfg = run_config(load_scenario(_small(tmp_path, route="scout", t_max=10)), "as")
    node = SupporterNode(cfg, speculate=False)
    with pytest.raises(DecodeError, match="scout route put it at"):
        node.on_message("sense/supporter", control.encode(control.Sense(0, (6, 10), (0.0,) * 49)))


def test_the_supporter_node_sends_its_fly_after_the_abstraction(tmp_path: Path) -> None:
    scen = load_scenario(_small(tmp_path, route="scout", t_max=10))
    cfg = run_config(scen, "as")
    ref = InProcessRobots(cfg)
    truth = np.asarray(build_map(scen.map)).ravel()
    node = SupporterNode(cfg, speculate=True)
    start = cfg.supporter_route[0]
    vals = tuple(float(v) for v in truth[window_cells(start, cfg.supporter_window, cfg.shape)])
    sense = control.encode(control.Sense(0, start, vals))
    assert node.on_message("sense/supporter", sense) == []
    while node.idle():  # speculation changes nothing sent
        pass
    seen = truth[window_cells(cfg.seeker_start, cfg.seeker_window, cfg.shape)]
    path = ref.seeker.on_sense(0, cfg.seeker_start, seen)
    out = node.on_message("path", path, 0)
    assert [k for k, _ in out] == ["abstraction", "fly"]
    m = control.decode(out[1][1])
    assert isinstance(m, control.Fly) and m.tick == 1 and reachable(start, m.pos, 1, cfg.shape)
    assert node.on_message("path", path, 0) == out  # a repeat: the very bytes again


def test_frameworks_syntax() -> None:
    assert parse_frameworks("FI,AS,AS@scout,FI@scout,U") == (
        "FI",
        "AS",
        "AS@scout",
        "FI@scout",
        "U",
    )
    assert "AS:guarded@scout" in parse_frameworks("FI,AS:guarded@scout,U")
    assert parse_frameworks("FI,FI@scout,U") == ("FI", "FI@scout", "U")  # no AS: FI@scout's triple
    for bad in (
        "FI,U@scout,AS,U",
        "FI,AS@nowhere,U",
        "FI,AS:nope@scout,U",
        "FI,XS@scout,U",
        "FI,U",
    ):
        with pytest.raises(ScenarioError, match="--frameworks"):
            parse_frameworks(bad)


def test_fixed_and_scout_on_the_same_simulation() -> None:
    maze = load_scenario("maze").replace(max_steps=40)
    fws = ("FI", "AS", "AS@fixed", "AS@scout", "U")
    r = simulate(maze, 0, 0, fws)
    assert r.runs["AS"] == r.runs["AS@fixed"]  # @fixed is the scenario's own route
    assert r.runs["AS"]["fly_bytes"] == 0 and r.runs["AS@scout"]["fly_bytes"] > 0
    assert r.runs["AS@scout"]["paper_bits"] != r.runs["AS"]["paper_bits"]


@pytest.mark.parametrize("mode", ["as", "fi"])
def test_a_scout_recording_verifies_and_accounts_its_flies(tmp_path: Path, mode: str) -> None:
    scen = load_scenario(_small(tmp_path, route="scout", t_max=20, speed=2))
    ep, fi = make_recording(tmp_path / "r.mcap", scen, mode)
    rec = open_recording(tmp_path / "r.mcap")
    v = verify(rec)
    assert v.ok, v.divergence
    assert v.messages == ep.steps + 2 * ep.messages + ep.flies  # every fly reproduced too
    i = info(rec)
    assert (i.flies, i.fly_bytes) == (ep.flies, ep.fly_bytes) and i.flies > 0
    assert i.paper_bits == ep.paper_bits and i.fi_bits == fi and i.summary_agrees is True
    assert i.robots["supporter"]["bytes"] == ep.payload_bytes + ep.fly_bytes + len(
        control.encode(control.Report("supporter", REPORTS["supporter"]))
    )
    assert not i.problems
    run = ticks(rec)
    assert supporter_cells(rec, run)[: len(ep.supporter_trail)] == ep.supporter_trail


def test_verify_names_a_changed_fly(tmp_path: Path) -> None:
    scen = load_scenario(_small(tmp_path, route="scout", t_max=20))
    make_recording(tmp_path / "r.mcap", scen)
    bad = tmp_path / "bad.mcap"
    seen = {"n": 0}

    def edit(i: int, topic: str, data: bytes) -> bytes:
        if topic != f"commap/{RUN}/fly":
            return data
        seen["n"] += 1
        if seen["n"] != 3:
            return data
        m = control.decode(data)
        assert isinstance(m, control.Fly)
        return control.encode(control.Fly(m.tick, (m.pos[0], m.pos[1] + 1)))

    rewrite(tmp_path / "r.mcap", bad, edit)
    v = verify(open_recording(bad))
    assert not v.ok and v.divergence is not None
    assert (v.divergence.tick, v.divergence.topic) == (2, "fly")


@pytest.mark.integration
def test_distributed_scout_equals_in_process(procs: Procs, tmp_path: Path) -> None:
    """Three processes over Zenoh: the same bytes as in-process, the flies recorded, the
    Supporter's Senses still sent ahead (after its fly), and the recording verifies."""
    scen_path = _small(tmp_path, route="scout", t_max=24, speed=2)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    procs.start("seeker", "seeker", "--connect", endpoint)
    procs.start("supporter", "supporter", "--connect", endpoint)
    procs.start(
        "world", "world", "--scenario", str(scen_path), "--listen", endpoint, "--run-id", "t1",
        "--record", str(tmp_path / "run.mcap"), "--summary", str(tmp_path / "summary.json"),
    )  # fmt: skip
    for name in ("world", "seeker", "supporter"):
        code, out = procs.wait(name)
        assert code == 0, f"{name}: {out}"
    got = json.loads((tmp_path / "summary.json").read_text())
    ref = run_episode(load_scenario(scen_path), "as")
    assert got["payloads"] == [p.hex() for p in ref.payloads]
    assert [tuple(c) for c in got["trail"]] == ref.trail and got["cost"] == ref.cost
    assert [tuple(c) for c in got["supporter_trail"]] == ref.supporter_trail
    assert (got["flies"], got["fly_bytes"]) == (ref.flies, ref.fly_bytes)
    rec = open_recording(tmp_path / "run.mcap")
    kinds = [m.suffix for m in rec.messages]
    assert kinds.count("fly") == ref.flies
    ahead = [i for i, k in enumerate(kinds) if k == "sense/supporter" and kinds[i - 1] == "fly"]
    assert ahead, "no Supporter Sense went out ahead of its tick"
    v = verify(rec)
    assert v.ok, v.divergence
    assert info(rec).flies == ref.flies
