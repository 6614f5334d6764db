from __future__ import annotations

import heapq

import numpy as np
import pytest

from seeker.planner import MOVES, cell_cost, path_cost, plan, planning_cost


def reference_cost(cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """Textbook Dijkstra over cells (entering a cell costs its value), pure Python."""
    dist = {start: 0.0}
    heap = [(0.0, start)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) == goal:
            return d
        if d > dist[(r, c)]:
            continue
        for dr, dc in MOVES:
            n = (r + dr, c + dc)
            if 0 <= n[0] < cost.shape[0] and 0 <= n[1] < cost.shape[1]:
                nd = d + cost[n]
                if nd < dist.get(n, np.inf):
                    dist[n] = nd
                    heapq.heappush(heap, (nd, n))
    return np.inf


@pytest.mark.parametrize("seed", range(25))
def test_plan_is_optimal_and_valid(seed: int) -> None:
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(3, 15)), int(rng.integers(3, 15)))
    x = np.where(rng.random(shape) < 0.3, 1.0, rng.random(shape) * 0.5)
    cost = cell_cost(x, 0.025, 0.501)
    start = (int(rng.integers(shape[0])), int(rng.integers(shape[1])))
    goal = (int(rng.integers(shape[0])), int(rng.integers(shape[1])))
    p = plan(cost, start, goal)
    assert p.path[0] == start and p.path[-1] == goal
    for a, b in zip(p.path, p.path[1:], strict=False):
        assert abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1
    assert p.cost == pytest.approx(reference_cost(cost, start, goal), rel=1e-12)
    assert p.cost == pytest.approx(path_cost(cost, list(p.path)))


def test_infeasible_cells_avoided_when_a_feasible_path_exists() -> None:
    x = np.zeros((5, 5))
    x[1:4, 2] = 1.0  # a wall with a way round
    p = plan(cell_cost(x, 0.025, 0.501), (2, 0), (2, 4))
    assert all(x[c] <= 0.501 for c in p.path)


def test_cost_formula() -> None:
    x = np.array([[0.0, 0.5, 0.501, 0.6]])
    c = cell_cost(x, 0.025, 0.501)
    assert c.ravel().tolist() == pytest.approx([0.025, 0.525, 0.526, 4 * 0.526])


def test_known_walls_cost_more_than_estimated_ones() -> None:
    x = np.array([[0.0, 0.9, 0.9]])
    known = np.array([[True, True, False]])
    c = planning_cost(x, known, 0.025, 0.501)
    assert c[0, 1] == pytest.approx(3 * c[0, 2])


def test_ties_break_in_move_order() -> None:
    # uniform costs: every monotone path is optimal; UP/DOWN come before LEFT/RIGHT
    cost = np.full((4, 4), 1.0)
    p = plan(cost, (0, 0), (3, 3))
    assert p.path == ((0, 0), (1, 0), (2, 0), (3, 0), (3, 1), (3, 2), (3, 3))
    assert plan(cost, (0, 0), (3, 3)) == p


@pytest.mark.parametrize("seed", range(25))
def test_bounding_path_changes_nothing(seed: int) -> None:
    """``via`` only lets Dijkstra stop early: the plan is the same, to the cell."""
    rng = np.random.default_rng(100 + seed)
    shape = (int(rng.integers(4, 20)), int(rng.integers(4, 20)))
    x = np.where(rng.random(shape) < 0.3, 1.0, rng.random(shape) * 0.5)
    cost = cell_cost(x, 0.025, 0.501)
    start, goal = (0, 0), (shape[0] - 1, shape[1] - 1)
    # any path works as a bound: here the plan on a perturbed map
    via = plan(
        cell_cost(np.clip(x + rng.random(shape) * 0.3, 0, 1), 0.025, 0.501), start, goal
    ).path
    assert plan(cost, start, goal, via) == plan(cost, start, goal)


def test_a_nan_cost_is_refused() -> None:
    cost = np.ones((3, 3))
    cost[1, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        plan(cost, (0, 0), (2, 2))


def test_moves_of_a_path_are_its_steps_one_by_one() -> None:
    from seeker.planner import move_of, moves_of

    rng = np.random.default_rng(7)
    steps = ((-1, 0), (1, 0), (0, -1), (0, 1))
    for length in (0, 1, 2, 17, 300):
        path = [(50, 50)]
        for k in rng.integers(0, 4, length):
            path.append((path[-1][0] + steps[k][0], path[-1][1] + steps[k][1]))
        cells = tuple(path)
        assert moves_of(cells) == tuple(
            move_of(a, b) for a, b in zip(cells, cells[1:], strict=False)
        )
    with pytest.raises(ValueError, match="step 1 .* not a move"):
        moves_of(((0, 0), (0, 1), (1, 2)))
