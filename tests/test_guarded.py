"""The guarded encoder (``method = "guarded"``): it never sends an estimate that puts a cell the
Supporter has sensed on the wrong side of ε (a corridor closed, a wall opened) where sending
nothing would not; it sends nothing while the Seeker's route enters no wall the Supporter saw;
otherwise it ranks candidates by the Seeker's resulting route, known walls infeasible."""

from __future__ import annotations

import numpy as np
import pytest

from protocol.codebook import load_codebook, with_nothing
from protocol.decoder import Decoder
from protocol.grid import cell_cost
from protocol.knowledge import Knowledge
from protocol.window import window_cells
from supporter.encoder import candidates
from supporter.route_aware import RouteContext, _route, choose_route
from supporter.weights import path_weights

SHAPE = (15, 15)
A, EPS = 0.025, 0.501
CB = with_nothing(load_codebook())


def _world(truth: np.ndarray, center: tuple[int, int], seeker: tuple[int, int]):
    flat = truth.ravel()
    sensed = np.full(flat.size, np.nan)
    cells = window_cells(center, 7, SHAPE)
    sensed[cells] = flat[cells]
    mirror = Knowledge(SHAPE, 12)
    own = window_cells(seeker, 3, SHAPE)
    mirror.measure(own, flat[own])
    mirror.fill_values(sensed)
    return sensed, mirror


def _decode(ready, dec, theta):
    part = ready.base.with_rows(ready.rows(theta))
    for comp in part.pending:
        part.x[comp.var_ids] = dec.solve(comp)
    return np.where(np.isnan(part.x), 0.5, part.x)


def _wrong(x, truth, seen):
    return seen & ((x > EPS) != (truth.ravel() > EPS))


def _maze_window(seed: int) -> np.ndarray:
    """One-cell walls and corridors around the centre (a random comb), so that almost every
    coarse block mixes walls and free cells."""
    rng = np.random.default_rng(seed)
    truth = np.zeros(SHAPE)
    truth[::2, :] = 1.0
    truth[:, ::2] = 1.0
    truth[1::2, 1::2] = 0.0
    for r, c in np.argwhere(truth > 0):
        if rng.random() < 0.5 and 0 < r < 14 and 0 < c < 14:
            truth[r, c] = 0.0
    return truth


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("lam", [0.0, 0.001, 0.01])
def test_the_guarded_choice_never_misleads_on_a_sensed_cell(seed: int, lam: float) -> None:
    truth = _maze_window(seed)
    truth[7, 1] = truth[7, 13] = 0.0
    center, seeker, goal = (7, 7), (7, 1), (7, 13)
    sensed, mirror = _world(truth, center, seeker)
    path = tuple((7, c) for c in range(1, 14))  # straight across: it enters the walls it saw
    ctx = RouteContext(path, goal, A, EPS, "measured")
    w = path_weights(list(path), SHAPE, 3.33)
    dec = Decoder()
    ready = candidates(CB, center, mirror, dec, sensed)
    got = choose_route(ready, dec, sensed, w, lam, ctx, guard=True)
    seen = np.isfinite(sensed)
    nothing = len(CB) - 1
    before = _wrong(_decode(ready, dec, nothing), truth, seen)
    after = _wrong(_decode(ready, dec, got.theta), truth, seen)
    assert not (after & ~before).any(), CB.templates[got.theta].name


@pytest.mark.parametrize("guard", [False, True])
def test_away_from_the_route_only_the_unguarded_method_closes_corridors(guard: bool) -> None:
    """The Seeker's route runs below the window: every candidate leads it the same way, so the
    route-aware method falls back on the paper's J and, with dear bits, sends coarse blocks over
    the comb that close corridors (they persist: in a maze without loops a closed corridor
    on the only way to the goal costs the Seeker the whole maze later). The guarded one sends
    nothing."""
    misled = 0
    for seed in range(6):
        truth = _maze_window(seed)
        truth[13:, :] = 0.0
        sensed, mirror = _world(truth, (7, 7), (14, 1))
        path = tuple((14, c) for c in range(1, 14))
        ctx = RouteContext(path, (14, 13), A, EPS, "measured")
        w = path_weights(list(path), SHAPE, 3.33)
        dec = Decoder()
        ready = candidates(CB, (7, 7), mirror, dec, sensed)
        got = choose_route(ready, dec, sensed, w, 0.002, ctx, guard=guard)
        seen = np.isfinite(sensed)
        before = _wrong(_decode(ready, dec, len(CB) - 1), truth, seen)
        misled += bool((_wrong(_decode(ready, dec, got.theta), truth, seen) & ~before).any())
        if guard:
            assert CB.templates[got.theta].name == "nothing"
    assert misled == 0 if guard else misled > 0


def test_nothing_is_sent_while_the_route_enters_no_sensed_wall() -> None:
    truth = np.zeros(SHAPE)
    truth[:14, 7] = 1.0  # a one-cell wall with its gap at the bottom
    sensed, mirror = _world(truth, (7, 7), (13, 5))
    path = ((13, 5), (14, 5), (14, 6), (14, 7), (14, 8), (14, 9))  # through the gap: sound
    ctx = RouteContext(path, (14, 9), A, EPS, "measured")
    w = path_weights(list(path), SHAPE, 3.33)
    dec = Decoder()
    ready = candidates(CB, (7, 7), mirror, dec, sensed)
    got = choose_route(ready, dec, sensed, w, 0.0, ctx, guard=True)
    assert CB.templates[got.theta].name == "nothing" and got.bits == CB.index_bits
    # a pocket in the window, open to the west, the Seeker heading straight into it: walking in
    # and out again is longer than going round at once, so something is sent, and the route on
    # the Seeker's new estimate keeps out of the walls the Supporter saw
    truth[4, 4:8] = truth[10, 4:8] = 1.0
    sensed, mirror = _world(truth, (7, 7), (7, 1))
    path = tuple((7, c) for c in range(1, 14))
    ctx = RouteContext(path, (7, 13), A, EPS, "measured")
    ready = candidates(CB, (7, 7), mirror, dec, sensed)
    got = choose_route(
        ready, dec, sensed, path_weights(list(path), SHAPE, 3.33), 0.0, ctx, guard=True
    )
    assert got.bits > CB.index_bits
    costs = [c for c in got.costs if np.isfinite(c)]
    assert got.costs[-1] > min(costs)  # nothing was a candidate, and lost
    x = _decode(ready, dec, got.theta)
    cost = np.where(mirror.fixed & (x > EPS), cell_cost(x, A, EPS) * x.size, cell_cost(x, A, EPS))
    route = _route(cost.reshape(SHAPE), (7, 1), (7, 13))
    seen = np.isfinite(sensed)
    assert not (seen[route] & (truth.ravel()[route] > EPS)).any()  # beyond the window: unknown


def test_a_route_into_a_sensed_wall_is_priced_as_walked_up_to_it_then_round() -> None:
    from supporter.route_aware import _dist, _repaired

    price = np.full(SHAPE, 1.0)
    price[:14, 7] = 1e6  # the sensed wall, its gap at the bottom row
    wall = (price > 1.0).ravel()
    to_go = _dist(price, (7, 9))
    route = np.array([7 * 15 + c for c in range(6, 10)])  # from (7, 5): into the wall at (7, 7)
    start = 7 * 15 + 5
    # one cell walked, then the shortest way round from (7, 6): 7 down, 3 right, 7 up = 17
    assert _repaired(route, price.ravel(), to_go, wall, start) == 1.0 + 17.0
    assert _repaired(route[:1], price.ravel(), to_go, wall, start) == 1.0  # meets no wall
    assert _repaired(route[1:], price.ravel(), to_go, wall, 7 * 15 + 6) == 17.0


def test_a_candidate_that_does_not_shorten_the_way_is_not_sent() -> None:
    """The Seeker's route meets a wall the Supporter sensed far from its window (so the gate
    opens), but no candidate changes that route: nothing is sent. The route-aware method lets
    the paper's J decide such a tie and, at λ₀ = 0, sends the window."""
    truth = _maze_window(1)
    truth[12:, :] = 0.0
    truth[14, 7] = 1.0  # a wall on the Seeker's way, sensed earlier (outside today's window)
    sensed, mirror = _world(truth, (3, 7), (14, 1))
    sensed[14 * 15 + 7] = 1.0
    path = tuple((14, c) for c in range(1, 14))
    ctx = RouteContext(path, (14, 13), A, EPS, "measured")
    w = path_weights(list(path), SHAPE, 3.33)
    dec = Decoder()
    ready = candidates(CB, (3, 7), mirror, dec, sensed)
    got = choose_route(ready, dec, sensed, w, 0.0, ctx, guard=True)
    assert CB.templates[got.theta].name == "nothing"
    assert choose_route(ready, dec, sensed, w, 0.0, ctx, guard=False).bits > CB.index_bits


def test_a_guarded_episode_is_deterministic_and_its_hello_round_trips() -> None:
    """Same bytes with a shared or a separate decoder (the mirror predicts the Seeker exactly),
    and the method travels in the hello with the empty template appended."""
    from protocol import control
    from tools.experiments.inprocess import InProcessRobots
    from world.episode import lockstep, run_config
    from world.scenario import load_scenario

    maze = load_scenario("maze").replace(method="guarded", max_steps=40)
    maze = maze.replace(supporter_route=maze.supporter_route[:20])
    cfg = run_config(maze, "as")
    assert cfg.codebook.templates[-1].blocks == () and cfg.method == "guarded"
    back = control.decode(control.encode(control.Hello("r1", "seeker", cfg)))
    assert isinstance(back, control.Hello) and back.config == cfg
    a = lockstep(maze, cfg, InProcessRobots(cfg, share_decoder=True))
    b = lockstep(maze, cfg, InProcessRobots(cfg, share_decoder=False))
    assert a.payloads == b.payloads and a.trail == b.trail and len(a.payloads) == 20
