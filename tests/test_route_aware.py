"""The route-aware encoder: it never opens a phantom passage the paper's J would open, and its
choice is the argmin of J_route evaluated from scratch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol.codebook import load_codebook, with_nothing
from protocol.decoder import Decoder
from protocol.grid import cell_cost
from protocol.knowledge import Knowledge
from protocol.window import window_cells
from supporter.encoder import candidates, choose
from supporter.route_aware import RouteContext, _route, choose_route
from supporter.weights import path_weights

SHAPE = (15, 15)
A, EPS = 0.025, 0.501


def _wall_world():
    """A one-cell wall down column 7 with its only gap at the bottom row; the Seeker stands left
    of it, its goal right of it; the Supporter's 7x7 window is centred on the wall."""
    truth = np.zeros(SHAPE)
    truth[:14, 7] = 1.0
    flat = truth.ravel()
    center = (7, 7)
    sensed = np.full(flat.size, np.nan)
    cells = window_cells(center, 7, SHAPE)
    sensed[cells] = flat[cells]
    mirror = Knowledge(SHAPE, 12)
    seeker = window_cells((7, 5), 3, SHAPE)
    mirror.measure(seeker, np.where(np.isfinite(sensed[seeker]), sensed[seeker], flat[seeker]))
    mirror.fill_values(sensed)
    path = tuple([(7, 5), (7, 6), (7, 7), (7, 8), (7, 9)])  # the Seeker's prior: straight on
    return truth, center, sensed, mirror, path


def test_a_coarse_block_over_a_one_cell_wall_is_not_sent() -> None:
    truth, center, sensed, mirror, path = _wall_world()
    cb = with_nothing(load_codebook())
    w = path_weights(list(path), SHAPE, 3.0)
    lam = 0.1  # dear bits: the paper's J sends one mean over the window (1/7 < ε: no wall)
    paper = choose(load_codebook(), center, mirror, Decoder(), sensed, w, lam)
    assert cb.templates[paper.theta].name == "mean"
    ctx = RouteContext(path, (7, 9), A, EPS, "measured")
    dec = Decoder()
    ready = candidates(cb, center, mirror, dec, sensed)
    got = choose_route(ready, dec, sensed, w, lam, ctx)
    assert cb.templates[got.theta].name != "mean"
    # the Seeker's path on what it will know after θ* avoids every wall cell the Supporter saw
    part = ready.base.with_rows(ready.rows(got.theta))
    for comp in part.pending:
        part.x[comp.var_ids] = dec.solve(comp)
    x = np.where(np.isnan(part.x), 0.5, part.x)
    cells = _route(cell_cost(x, A, EPS).reshape(SHAPE), path[0], (7, 9))
    assert not ((truth.ravel()[cells] > EPS) & np.isfinite(sensed[cells])).any()


@pytest.mark.parametrize("flip", [0.0, 4.0])
@pytest.mark.parametrize("lam", [0.0, 0.001, 0.01])
def test_choose_route_is_the_argmin_of_j_route_from_scratch(
    lam: float, flip: float, monkeypatch
) -> None:
    import supporter.route_aware as route_aware

    monkeypatch.setattr(route_aware, "FLIP_WEIGHT", flip)
    _, center, sensed, mirror, path = _wall_world()
    cb = with_nothing(load_codebook())
    w = path_weights(list(path), SHAPE, 3.0)
    ctx = RouteContext(path, (7, 9), A, EPS, "measured")
    dec = Decoder()
    got = choose_route(candidates(cb, center, mirror, dec, sensed), dec, sensed, w, lam, ctx)
    seen = np.isfinite(sensed)
    want = []
    for theta in range(len(cb)):
        fresh = Decoder()
        ready = candidates(cb, center, mirror, fresh, sensed)
        x = fresh.decode(mirror, ready.rows(theta)).x
        err = np.where(seen, np.nan_to_num(sensed) - np.nan_to_num(x), 0.0)
        w2 = np.where(seen, w.ravel() ** 2, 0.0)
        d = float(np.sum(w2 * err * err))
        crossed = seen & ((np.nan_to_num(x) > EPS) != (np.nan_to_num(sensed) > EPS))
        d += flip * float(w2[crossed].sum())
        guess = np.where(np.isnan(x), 0.0, x)  # the NaN cells here all lie on the path
        cost = cell_cost(guess, A, EPS)
        cost = np.where(mirror.fixed & (guess > EPS), cost * guess.size, cost)
        cells = _route(cost.reshape(SHAPE), path[0], (7, 9))
        true = cell_cost(np.nan_to_num(sensed), A, EPS)
        price = np.where(seen[cells], true[cells], cell_cost(guess, A, EPS)[cells]).sum()
        want.append(d + price + lam * ready.bits[theta])
    best = min(range(len(cb)), key=lambda t: (want[t], t))
    assert got.theta == best
    for theta, c in enumerate(got.costs):
        if math.isinf(c):  # pruned: it could not have won
            assert want[theta] > want[best] or (want[theta] == want[best] and theta > best)
        else:
            assert c == pytest.approx(want[theta], rel=1e-9)
    assert ready.bits[len(cb) - 1] == cb.index_bits  # "nothing": n_θ = n_i
