"""The route-aware encoder (``[encoder] method = "route"``): judge θ by where it sends the Seeker.

The paper's J (eq. ``encoder``) scores a candidate by its path-weighted squared error. That error
is blind to the one thing the Seeker does with the map: plan on it. A coarse block whose mean is
below ε over a one-cell wall opens a phantom passage; one above ε over a corridor closes a real
one; both can have a small squared error and send the Seeker the wrong way, which can leave it
worse off than with no information at all.

This method adds the consequence. For every candidate θ the Supporter already decodes, on its
mirror, the exact estimate x̂(θ) the Seeker will hold after receiving θ. It replans the Seeker's
path on x̂(θ) (from the Seeker's position, the start of π*_t, to the goal, with the Seeker's own
cell cost) and prices that path with what the Supporter knows to be true::

    J_route(θ) = ||W ∘ (x̃ − x̂(θ))||² + λ₀·n_θ + C(θ)
    C(θ)       = Σ over the cells the replanned path enters of  c_ε(x̃_p)   if p was sensed,
                                                                c_ε(x̂_p)   otherwise

(``c_ε`` is eq. ``cell_cost``). A path through a wall the Supporter has seen costs ``N (ε + a)``
per wall cell, so a candidate that opens a phantom passage loses; one that hides a corridor sends
the path round through dearer cells, and loses too. Where the candidates lead to the same path,
C is the same for all and the paper's J decides. The codebook gains one template that sends no
value (``n_θ = n_i``, :func:`protocol.codebook.with_nothing`): if every candidate misleads, the
Supporter can say nothing.

What the Supporter cannot know it takes as the Seeker's prior: a cell the Seeker measured but the
Supporter never sensed decodes to NaN on the mirror; it is planned at 0 if it lies on π*_t (the
Seeker planned through it, so it is feasible) and at ½ otherwise. The replanned path is a
prediction used for scoring only; the normative decoder and the mirror are unchanged, so the
Seeker needs nothing new. Ties go to the lowest θ, as in the paper's encoder.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from protocol.decoder import Decoder, WarmState
from protocol.grid import MOVES, cell_cost
from protocol.knowledge import Rows

from .encoder import BOUND_MARGIN, Candidates, Choice, _bound, _rows_key

Cell = tuple[int, int]
FloatArray = npt.NDArray[np.float64]
TIE_TOL = 1e-9
# weight of a sensed cell whose estimate lies on the other side of ε from the truth, on top of
# its squared error (feasibility-aware distortion); 0 is the paper's distortion
FLIP_WEIGHT = 0.0
# the guarded method's weight of the route's price: one cell more (a·ROUTE_WEIGHT = 250 at the
# paper's a) outweighs any change of distortion a 7×7 window can make (49 cells, w ≤ 1, error
# ≤ 1), so candidates are ranked by their route first and by the paper's J among equal routes
ROUTE_WEIGHT = 1e4
# price a route that meets a sensed wall as walked up to it and then round it (:func:`_repaired`)
# rather than through it at N(ε + a): measured and not adopted (docs/encoder.md)
REPAIR = False


@dataclass(frozen=True, slots=True)
class RouteContext:
    """What the Supporter knows of the Seeker's planning: its path π*_t (which starts at the
    Seeker's position), its goal, ``a``, ``ε`` and how it prices measured walls."""

    path: tuple[Cell, ...]
    goal: Cell
    a: float
    epsilon: float
    walls: str


def choose_route(
    ready: Candidates,
    decoder: Decoder,
    sensed: FloatArray,
    weights: FloatArray,
    lambda0: float,
    ctx: RouteContext,
    cells: npt.NDArray[np.int64] | None = None,
    guard: bool = False,
) -> Choice:
    """The θ of least ``J_route`` (module docstring); ties to the lowest θ.

    With ``guard`` (method ``"guarded"``), a candidate is admissible only if its estimate puts
    no sensed cell on the other side of ε from the truth where sending nothing does not
    (:func:`misleads`); the template that sends nothing is always admissible.

    ``weights`` is the map of path weights, or, with ``cells`` (the flat indices of every cell
    sensed so far, sorted), the weights of those cells only, as in ``encoder.choose_steps``.
    """
    bits = ready.bits
    if ready.base is None:
        return Choice(0, ready.blocks[0], ready.levels[0], bits[0], (0.0,))
    shape = ready.mirror.shape
    seen = np.isfinite(sensed)
    if cells is None:
        cells = np.flatnonzero(seen)
        weights = weights.ravel()[cells]
    w2 = np.asarray(weights, dtype=np.float64) ** 2
    truth_at = sensed[cells]  # J's terms: the sensed cells only
    truth = np.where(seen, sensed, 0.0)
    true_cost = np.where(seen, cell_cost(truth, ctx.a, ctx.epsilon), np.nan)
    on_path = np.zeros(sensed.size, dtype=bool)
    on_path[[r * shape[1] + c for r, c in ctx.path]] = True
    fixed = ready.mirror.fixed
    start, goal = ctx.path[0], ctx.goal
    # a cell's price does not depend on θ: sensed cells have their true cost, and a cell the
    # Supporter never sensed lies in no row, so every candidate leaves its estimate alone. The
    # cheapest priced path is then a lower bound of every C(θ), and J_route(θ) >= the paper's
    # distortion bound + λ₀ n_θ + that: the paper's exact pruning carries over.
    prior = np.where(fixed & ~seen, np.where(on_path, 0.0, 0.5), 0.5)
    if guard:  # the route's length, known walls infeasible, at a weight that puts it first
        price = np.where(seen, true_cost, ctx.a) * ROUTE_WEIGHT
    else:
        price = np.where(seen, true_cost, cell_cost(prior, ctx.a, ctx.epsilon))
    to_go = _dist(price.reshape(shape), goal)  # the shortest way round the sensed walls
    floor = float(to_go[start[0] * shape[1] + start[1]])
    wall = seen & (truth > ctx.epsilon)
    scored: dict[bytes, float] = {}
    costs = [math.inf] * len(bits)
    best = (math.inf, len(bits))
    silent = math.inf  # the route price of sending nothing (evaluated first: fewest bits)
    wrong0: npt.NDArray[np.bool_] | None = None  # the cells sending nothing leaves misleading
    if guard:
        x0 = ready.base.with_rows(Rows.empty())
        for comp in x0.pending:
            x0.x[comp.var_ids] = decoder.solve(comp)
        wrong0 = _wrong_side(x0.x[cells], truth_at, ctx.epsilon)
    warm0 = decoder.checkpoint()  # warm starts as in encoder.choose_steps (speed only)
    after: dict[bytes, WarmState] = {}
    key_of: dict[int, bytes] = {}
    for theta in ready.order():
        rows = ready.rows(theta)
        key = key_of[theta] = _rows_key(rows)
        if key not in scored:
            if floor + lambda0 * bits[theta] > best[0]:
                continue
            part = ready.base.with_rows(rows)
            if part.pending and _bound(part, w2, truth_at, cells) + floor + lambda0 * bits[
                theta
            ] > best[0] * (1.0 + BOUND_MARGIN):
                continue  # cannot win even with an exact reconstruction and the cheapest path
            if part.pending:
                decoder.rollback(warm0)
                for comp in part.pending:
                    part.x[comp.var_ids] = decoder.solve(comp)
                after[key] = decoder.checkpoint()
            x = part.x
            err = truth_at - np.nan_to_num(x[cells], nan=0.0)
            distortion = float(np.dot(w2, err * err))
            if FLIP_WEIGHT:
                at = np.nan_to_num(x[cells], nan=0.0)
                flip = (at > ctx.epsilon) != (truth_at > ctx.epsilon)
                distortion += FLIP_WEIGHT * float(w2[flip].sum())
            if wrong0 is not None and misleads(x[cells], truth_at, ctx.epsilon, wrong0):
                scored[key] = math.inf  # inadmissible: it would mislead on a known cell
                continue
            guess = np.where(np.isnan(x), prior, x)
            plan_cost = _planning_cost(guess, fixed, ctx).reshape(shape)
            route = _route(plan_cost, start, goal, ctx.path)
            if guard and REPAIR:
                route_price = _repaired(route, price, to_go, wall, start[0] * shape[1] + start[1])
            else:
                route_price = float(price[route].sum())
            if guard:
                if not rows.levels.size:
                    silent = min(silent, route_price)
                elif route_price >= silent * (1.0 - TIE_TOL):
                    scored[key] = math.inf  # it does not shorten the Seeker's way: not sent
                    continue
            scored[key] = distortion + route_price
        costs[theta] = scored[key] + lambda0 * bits[theta]
        best = min(best, (costs[theta], theta))
    theta = best[1]
    decoder.rollback(after.get(key_of.get(theta, b""), warm0))
    return Choice(theta, ready.blocks[theta], ready.levels[theta], bits[theta], tuple(costs))


def _repaired(
    route: npt.NDArray[np.int64],
    price: FloatArray,
    to_go: FloatArray,
    wall: npt.NDArray[np.bool_],
    start: int,
) -> float:
    """The price of ``route`` repaired where it meets a wall the Supporter sensed: its cells up
    to that wall, then the shortest way from the last of them round the sensed walls (what the
    Seeker will do once it measures the wall). A route that meets none costs its own cells.

    At least ``to_go[start]`` (a path from the start), so the pruning bound still holds."""
    hit = np.flatnonzero(wall[route])
    if not hit.size:
        return float(price[route].sum())
    i = int(hit[0])
    before = int(route[i - 1]) if i else start
    return float(price[route[:i]].sum()) + float(to_go[before])


def _nothing(ready: Candidates) -> int | None:
    """The lowest θ that sends no value now (``k_θ = 0``: the empty template, or one whose every
    block the Seeker already knows), or ``None``."""
    empty = [theta for theta in range(len(ready.bits)) if not ready.blocks[theta]]
    return min(empty) if empty else None


def _wrong_side(x: FloatArray, truth: FloatArray, epsilon: float) -> npt.NDArray[np.bool_]:
    """Where the estimate ``x`` (NaN: the prior ½) and the truth lie on opposite sides of ε."""
    guess = np.where(np.isnan(x), 0.5, x)
    return (guess > epsilon) != (truth > epsilon)


def misleads(
    x: FloatArray, truth: FloatArray, epsilon: float, wrong0: npt.NDArray[np.bool_]
) -> bool:
    """Whether the estimate ``x`` of the sensed cells puts one on the other side of ε from
    ``truth`` where ``wrong0`` (the estimate after sending nothing) does not: it would close a
    corridor the Supporter has seen free, or open a wall it has seen."""
    return bool((_wrong_side(x, truth, epsilon) & ~wrong0).any())


def _planning_cost(x: FloatArray, fixed: npt.NDArray[np.bool_], ctx: RouteContext) -> FloatArray:
    """The Seeker's planning cost (``seeker.planner.planning_cost``, which the Supporter may
    not import): eq. ``cell_cost``, measured walls ``N`` times dearer unless walls = "paper"."""
    cost = cell_cost(x, ctx.a, ctx.epsilon)
    if ctx.walls == "paper":
        return cost
    return np.where(fixed & (x > ctx.epsilon), cost * x.size, cost)


@lru_cache(maxsize=8)
def _grid(
    rows: int, cols: int
) -> tuple[
    npt.NDArray[np.int32], npt.NDArray[np.int32], npt.NDArray[np.int64], npt.NDArray[np.int64]
]:
    """The reversed 4-neighbour grid in CSR (indptr, indices, degree) and each cell's neighbour
    per move of ``MOVES`` (``rows*cols`` off the map)."""
    n = rows * cols
    r, c = np.divmod(np.arange(n), cols)
    nb = np.empty((len(MOVES), n), dtype=np.int64)
    for k, (dr, dc) in enumerate(MOVES):
        ok = (r + dr >= 0) & (r + dr < rows) & (c + dc >= 0) & (c + dc < cols)
        nb[k] = np.where(ok, (r + dr) * cols + (c + dc), n)
    frm = np.repeat(np.arange(n), len(MOVES)).reshape(n, len(MOVES)).T.ravel()
    to = nb.ravel()
    keep = to < n
    frm, to = frm[keep], to[keep]
    order = np.lexsort((to, frm))
    degree = np.bincount(frm, minlength=n)
    indptr = np.concatenate(([0], np.cumsum(degree))).astype(np.int32)
    return indptr, to[order].astype(np.int32), degree, nb


def _dist(cost: FloatArray, goal: Cell, limit: float = np.inf) -> FloatArray:
    """Cost-to-go to ``goal`` of every cell (cells entered; ``inf`` beyond ``limit``)."""
    rows, cols = cost.shape
    n = rows * cols
    indptr, indices, degree, _ = _grid(rows, cols)
    g = sp.csr_matrix((np.repeat(cost.ravel(), degree), indices, indptr), shape=(n, n))
    d = dijkstra(g, directed=True, indices=goal[0] * cols + goal[1], limit=limit)
    return np.asarray(d, dtype=np.float64)


def _route(
    cost: FloatArray, start: Cell, goal: Cell, via: tuple[Cell, ...] = ()
) -> npt.NDArray[np.int64]:
    """Flat indices of the cells a least-cost path from ``start`` to ``goal`` enters, walked with
    the Seeker's tie-breaking (the first of UP, DOWN, LEFT, RIGHT within ``TIE_TOL``).

    ``via`` (a path from ``start`` to ``goal``, e.g. the Seeker's π*_t) bounds the search: every
    cell of a least-cost path costs no more to go than the path does (seeker.planner.plan).
    """
    rows, cols = cost.shape
    n = rows * cols
    flat = cost.ravel()
    limit = np.inf
    if len(via) > 1 and via[0] == start and via[-1] == goal:
        limit = float(sum(flat[r * cols + c] for r, c in via[1:])) * (1 + 1e-6) + 1e-6
    dist = _dist(cost, goal, limit)
    nb = _grid(rows, cols)[3]
    value = np.append(flat + dist, np.inf)
    opts = value[nb]
    top = opts.min(axis=0)
    take = np.argmax(opts <= top + TIE_TOL * np.maximum(1.0, top), axis=0)
    nxt = nb[take, np.arange(n)].tolist()
    i, end = start[0] * cols + start[1], goal[0] * cols + goal[1]
    out: list[int] = []
    while i != end and len(out) < n and np.isfinite(dist[i]):
        i = nxt[i]
        out.append(i)
    return np.asarray(out, dtype=np.int64)
