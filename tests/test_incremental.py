"""The incremental planner gives exactly the reference planner's paths, ties included."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from seeker import _kernels
from seeker.incremental import IncrementalPlanner
from seeker.planner import Plan, cost_to_go, plan, planning_cost

# values on a coarse lattice make ties frequent; 0.9 and 1.0 are infeasible (ε = 0.501)
LEVELS = (0.0, 0.0, 0.25, 0.5, 0.5, 0.9, 1.0)


@st.composite
def episodes(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, list, tuple, tuple]:
    rows, cols = draw(st.integers(2, 12)), draw(st.integers(2, 12))
    n = rows * cols
    x = np.array(draw(st.lists(st.sampled_from(LEVELS), min_size=n, max_size=n))).reshape(
        rows, cols
    )
    known = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n))).reshape(rows, cols)
    cell = st.tuples(st.integers(0, rows - 1), st.integers(0, cols - 1))
    goal = draw(cell)
    # each replan: the start and a batch of cells whose value (and knownness) changes
    changes = draw(
        st.lists(
            st.tuples(
                cell,
                st.lists(
                    st.tuples(st.integers(0, n - 1), st.sampled_from(LEVELS), st.booleans()),
                    max_size=12,
                ),
            ),
            min_size=1,
            max_size=8,
        )
    )
    return x, known, changes, goal, (rows, cols)


@settings(max_examples=300, deadline=None)
@given(episodes())
def test_same_paths_as_full_dijkstra(case: tuple) -> None:
    x, known, changes, goal, shape = case
    a, eps = 0.025, 0.501
    inc = IncrementalPlanner(planning_cost(x, known, a, eps), goal)
    for start, batch in changes:
        for i, v, kn in batch:
            x.ravel()[i], known.ravel()[i] = v, kn
        cells = np.array([i for i, _, _ in batch], dtype=np.int64)
        inc.update(cells, planning_cost(x.ravel()[cells], known.ravel()[cells], a, eps, n=x.size))
        want = plan(planning_cost(x, known, a, eps), start, goal)
        got = inc.plan(start)
        assert got == want  # same cells, same float cost


def test_uniform_ties_follow_move_order() -> None:
    cost = np.full((4, 4), 1.0)
    inc = IncrementalPlanner(cost, (3, 3))
    assert inc.plan((0, 0)).path == ((0, 0), (1, 0), (2, 0), (3, 0), (3, 1), (3, 2), (3, 3))
    inc.update(np.array([4]), np.array([5.0]))  # (1, 0) now costly: the tie moves right
    assert inc.plan((0, 0)) == plan(
        np.where(np.arange(16).reshape(4, 4) == 4, 5.0, 1.0), (0, 0), (3, 3)
    )


def test_repair_is_local() -> None:
    """A change far behind the start (beyond its distance) is queued, not expanded."""
    cost = np.full((200, 200), 0.525)
    inc = IncrementalPlanner(cost, (100, 100))
    inc.plan((100, 110))
    inc.update(np.array([5 * 200 + 5]), np.array([3.0]))
    p = inc.plan((100, 109))
    assert inc.expanded == 0
    assert p == plan(
        np.where(np.arange(40000).reshape(200, 200) == 1005, 3.0, 0.525), (100, 109), (100, 100)
    )


def test_a_nan_cost_is_refused() -> None:
    inc = IncrementalPlanner(np.ones((3, 3)), (2, 2))
    with pytest.raises(ValueError, match="NaN"):
        inc.update(np.array([1]), np.array([np.nan]))


def test_a_large_change_restarts_from_a_full_search() -> None:
    """More than an eighth of the cells at once: a full Dijkstra, then repairs from there."""
    rng = np.random.default_rng(3)
    cost = rng.choice([0.025, 0.525, 9.0], size=(16, 16))
    inc = IncrementalPlanner(cost, (15, 15))
    assert inc.plan((0, 0)) == plan(cost, (0, 0), (15, 15))
    cells = rng.choice(256, size=100, replace=False)
    cost.ravel()[cells] = rng.choice([0.025, 0.525, 9.0], size=100)
    inc.update(cells, cost.ravel()[cells])
    assert inc.plan((0, 1)) == plan(cost, (0, 1), (15, 15))
    assert inc.expanded == 0 and inc.queued == 0  # the full search left nothing to repair
    cost.ravel()[[17, 18]] = 9.0
    inc.update(np.array([17, 18]), np.array([9.0, 9.0]))
    assert inc.plan((0, 1)) == plan(cost, (0, 1), (15, 15))


def test_an_unreachable_goal_is_reported_and_repairs_after() -> None:
    cost = np.ones((4, 5))
    cost[:, 2] = np.inf  # a wall no path crosses
    inc = IncrementalPlanner(cost, (3, 4))
    with pytest.raises(ValueError, match=r"goal \(3, 4\) is unreachable from \(0, 0\)"):
        inc.plan((0, 0))
    with pytest.raises(ValueError, match="unreachable"):
        plan(cost, (0, 0), (3, 4))
    cost[1, 2] = 2.0
    inc.update(np.array([1 * 5 + 2]), np.array([2.0]))
    assert inc.plan((0, 0)) == plan(cost, (0, 0), (3, 4))
    cost[1, 2] = np.inf  # closed again: the repair raises the cells behind it back to inf
    inc.update(np.array([1 * 5 + 2]), np.array([np.inf]))
    with pytest.raises(ValueError, match="unreachable"):
        inc.plan((0, 1))
    assert inc.plan((3, 3)) == plan(cost, (3, 3), (3, 4))


@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (7, 1)])
def test_thin_maps_and_goal_at_start(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(sum(shape))
    cost = rng.choice([0.025, 0.525], size=shape)
    goal = (shape[0] - 1, shape[1] - 1)
    inc = IncrementalPlanner(cost, goal)
    for start in [(0, 0), goal, (shape[0] // 2, shape[1] // 2)]:
        inc.update(np.array([start[0] * shape[1] + start[1]]), np.array([0.9]))
        cost[start] = 0.9
        got = inc.plan(start)
        assert got == plan(cost, start, goal)
    assert inc.plan(goal) == plan(cost, goal, goal)
    assert inc.plan(goal).path == (goal,) and inc.plan(goal).cost == 0.0


def test_cells_off_the_map_are_refused() -> None:
    inc = IncrementalPlanner(np.ones((3, 3)), (2, 2))
    with pytest.raises(ValueError, match="off the map"):
        inc.update(np.array([9]), np.array([1.0]))
    with pytest.raises(ValueError, match="off the map"):
        inc.update(np.array([-1]), np.array([1.0]))
    with pytest.raises(ValueError, match=r"start \(3, 0\) is off the 3x3 map"):
        inc.plan((3, 0))


@settings(max_examples=200, deadline=None)
@given(
    st.integers(1, 20),
    st.integers(1, 20),
    st.integers(0, 2**32 - 1),
    st.sampled_from([(0.025, 0.525), (0.025, 0.525, 276.0, 1.1e6), (1e-3, 1e9, np.inf)]),
)
def test_compiled_dijkstra_has_scipys_bits(rows: int, cols: int, seed: int, levels: tuple) -> None:
    """The first search (compiled) against scipy's Dijkstra: the same floats, inf included."""
    rng = np.random.default_rng(seed)
    cost = rng.choice(levels, size=(rows, cols)) * rng.choice([1.0, 1.0 + 2**-40], (rows, cols))
    goal = (int(rng.integers(rows)), int(rng.integers(cols)))
    got = _kernels.dijkstra(cost.ravel(), goal[0] * cols + goal[1], rows, cols)
    assert np.array_equal(got, cost_to_go(cost, goal).ravel())


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 30), st.sampled_from([0.0, 0.5, 1.0, 2.0, None]))))
def test_indexed_heap_pops_the_least_key_then_cell(ops: list) -> None:
    """Queue, re-key and remove in any order: the pops come out sorted by (key, cell), the order
    the lazy heapq list gave."""
    n = 31
    hkey, hid = np.empty(n), np.empty(n, np.int64)
    pos, hn = np.full(n, -1, np.int64), 0
    live: dict[int, float] = {}
    for cell, key in ops:
        if key is None:
            hn = _kernels._dequeue(hkey, hid, pos, hn, cell)
            live.pop(cell, None)
        else:
            hn = _kernels._queue(hkey, hid, pos, hn, cell, key)
            live[cell] = key
    popped = []
    while hn:
        cell = int(hid[0])
        popped.append((float(hkey[0]), cell))
        hn = _kernels._dequeue(hkey, hid, pos, hn, cell)
    assert popped == sorted((k, c) for c, k in live.items())
    assert (pos == -1).all()


def test_every_replan_of_an_episode_matches_full_dijkstra(monkeypatch: pytest.MonkeyPatch) -> None:
    """A whole AS episode (maze): at every replan the incremental plan is the reference's."""
    from tools.experiments.experiment import simulate
    from world.scenario import load_scenario

    calls = []
    inner = IncrementalPlanner.plan

    def checked(self: IncrementalPlanner, start: tuple[int, int]) -> Plan:
        got = inner(self, start)
        assert got == plan(self.cost.reshape(self.shape), start, self.goal)
        calls.append(got)
        return got

    monkeypatch.setattr(IncrementalPlanner, "plan", checked)
    simulate(load_scenario("maze"), 0, 0, ("AS",))
    assert len(calls) > 50
