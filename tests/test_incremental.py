"""The incremental planner gives exactly the reference planner's paths, ties included."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from seeker.incremental import IncrementalPlanner
from seeker.planner import plan, planning_cost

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
