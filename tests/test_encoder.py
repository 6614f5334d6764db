"""The encoder (Algorithm 1) against an exhaustive evaluation of J for every template."""

from __future__ import annotations

import math

import numpy as np
import pytest

import protocol.qp
from protocol.codebook import load_codebook
from protocol.decoder import Decoder
from protocol.knowledge import Knowledge, Rows
from protocol.window import window_cells
from supporter.encoder import candidate, candidates, choose, choose_from, choose_steps, decode_all
from supporter.weights import path_weights

SHAPE = (16, 16)


def exhaustive(cb, center, mirror, sensed, weights, lambda0) -> tuple[int, list[float]]:
    """J(θ) for every θ, each decoded from scratch (fresh decoder, no pruning), and the argmin
    with ties to the lowest θ."""
    seen = np.isfinite(sensed)
    costs = []
    for theta in range(len(cb)):
        blocks, lv = candidate(cb, theta, center, mirror, sensed)
        x = Decoder().decode(mirror, Rows.from_blocks(blocks, lv)).x
        err = np.where(seen, sensed - np.nan_to_num(x, nan=0.0), 0.0)
        w2 = np.where(seen, weights.ravel() ** 2, 0.0)
        costs.append(
            float(np.dot(w2, err * err)) + lambda0 * (len(blocks) * mirror.n_m + cb.index_bits)
        )
    return min(range(len(cb)), key=lambda t: (costs[t], t)), costs


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("lambda0", [0.0, 0.0005, 0.004, 0.05])
def test_choose_is_the_argmin_of_j_over_an_episode(seed: int, lambda0: float) -> None:
    """A Supporter flying a diagonal route over a random map, the mirror growing tick by tick."""
    rng = np.random.default_rng(seed)
    cb = load_codebook()
    truth = np.where(rng.random(SHAPE) < 0.4, rng.integers(0, 2, SHAPE), rng.random(SHAPE))
    truth = truth.ravel().astype(float)
    mirror = Knowledge(SHAPE, 12)
    sensed = np.full(truth.size, np.nan)
    decoder = Decoder()  # one decoder for the whole flight: its cache must not change choices
    path = [(int(r), int(c)) for r, c in zip(range(2, 14), range(3, 15), strict=True)]
    route = [(3 + i, 2 + i + i % 3) for i in range(10)]
    for tick, center in enumerate(route):
        cells = window_cells(center, 7, SHAPE)
        sensed[cells] = truth[cells]
        mirror.fill_values(sensed)
        seeker = window_cells(path[tick], 3, SHAPE)
        mirror.measure(seeker, sensed[seeker])
        w = path_weights(path[tick:], SHAPE, 3.0)
        got = choose(cb, center, mirror, decoder, sensed, w, lambda0)
        want, costs = exhaustive(cb, center, mirror, sensed, w, lambda0)
        assert got.theta == want
        assert got.costs[want] == pytest.approx(costs[want], rel=1e-9, abs=1e-12)
        for theta, c in enumerate(got.costs):
            if math.isinf(c):  # pruned: it could not have won
                assert costs[theta] > costs[want] or (costs[theta] == costs[want] and theta > want)
            else:
                assert c == pytest.approx(costs[theta], rel=1e-9, abs=1e-12)
        mirror.add_rows(got.blocks, got.levels)


def _flight(seed: int):
    """The mirror, sensed map and weights of a few ticks of a flight, tick by tick."""
    rng = np.random.default_rng(seed)
    truth = np.where(rng.random(SHAPE) < 0.4, rng.integers(0, 2, SHAPE), rng.random(SHAPE))
    truth = truth.ravel().astype(float)
    mirror = Knowledge(SHAPE, 12)
    sensed = np.full(truth.size, np.nan)
    path = [(int(r), int(c)) for r, c in zip(range(2, 14), range(3, 15), strict=True)]
    for tick, center in enumerate([(3 + i, 2 + i + i % 3) for i in range(6)]):
        cells = window_cells(center, 7, SHAPE)
        sensed[cells] = truth[cells]
        mirror.fill_values(sensed)
        seeker = window_cells(path[tick], 3, SHAPE)
        mirror.measure(seeker, sensed[seeker])
        yield center, mirror, sensed, path_weights(path[tick:], SHAPE, 3.0)


def _counting_solves(monkeypatch) -> list[int]:
    import protocol.decoder

    calls = [0]
    real = protocol.decoder.solve_component

    def counted(*args):
        calls[0] += 1
        return real(*args)

    monkeypatch.setattr(protocol.decoder, "solve_component", counted)
    return calls


@pytest.mark.parametrize("seed", range(3))
def test_choose_steps_and_decode_all_change_no_choice(seed: int, monkeypatch) -> None:
    """Stepping the choice, or decoding every template beforehand, gives choose()'s choice; after
    decode_all a choice over the same candidates solves no QP at all."""
    cb = load_codebook()
    solves = _counting_solves(monkeypatch)
    decoder = Decoder()
    for center, mirror, sensed, w in _flight(seed):
        want = choose(cb, center, mirror, Decoder(), sensed, w, 0.0005)
        ready = candidates(cb, center, mirror, decoder, sensed)
        for _ in decode_all(ready, decoder):
            pass
        before = solves[0]
        got = choose_from(ready, decoder, sensed, w, 0.0005)
        assert solves[0] == before  # every decode it needs is in the cache now
        stepped = choose_steps(ready, Decoder(), sensed, w, 0.0005)
        while True:
            try:
                next(stepped)
            except StopIteration as done:
                again = done.value
                break
        for c in (got, again):
            assert (c.theta, c.bits) == (want.theta, want.bits)
            assert np.array_equal(c.levels, want.levels)
            # a cached decode is evaluated exactly instead of pruned: only inf entries may differ
            for mine, theirs in zip(c.costs, want.costs, strict=True):
                assert mine == theirs or math.inf in (mine, theirs)
        mirror.add_rows(want.blocks, want.levels)


@pytest.mark.parametrize("seed", range(2))
def test_each_candidate_warm_starts_from_the_tick_s_memory_and_the_winner_s_is_kept(
    seed: int, monkeypatch
) -> None:
    """Every candidate's QPs start from the memory the tick began with (not from the candidate
    tried before, whose rows it lacks), and the choice leaves the winner's memory behind: the
    memory of solving the winner alone from the tick's start (speed only, never a result)."""
    cb = load_codebook()
    decoder = Decoder(cache_size=0)  # no cache: every candidate that is not pruned is solved
    before_qp: list[tuple[bytes, ...]] = []
    real_solve = protocol.qp.solve

    def memory(d: Decoder) -> tuple[bytes, ...]:
        return tuple(a.tobytes() for a in d.checkpoint())

    def remembering(*args, **kw):
        before_qp.append(memory(decoder))
        return real_solve(*args, **kw)

    monkeypatch.setattr(protocol.qp, "solve", remembering)
    checked = 0
    for center, mirror, sensed, w in _flight(seed):
        ready = candidates(cb, center, mirror, decoder, sensed)
        start, snap = memory(decoder), decoder.checkpoint()
        before_qp.clear()
        got = choose_from(ready, decoder, sensed, w, 0.0005)
        solved = {
            ready.rows(t).cells.tobytes() + ready.rows(t).levels.tobytes()
            for t, c in enumerate(got.costs)
            if math.isfinite(c) and ready.base.with_rows(ready.rows(t)).pending
        }
        assert before_qp.count(start) >= len(solved)  # each solved candidate began from it
        kept = memory(decoder)
        part = ready.base.with_rows(Rows.from_blocks(got.blocks, got.levels))
        alone = Decoder(cache_size=0)
        alone.rollback(snap)
        for comp in part.pending:
            alone.solve(comp)
        assert memory(alone) == kept
        checked += len(solved) > 1
        mirror.add_rows(got.blocks, got.levels)
    assert checked  # some tick had several candidates to solve


def test_decode_all_leaves_the_warm_memory_as_it_found_it() -> None:
    """Speculation decodes every template, each from the memory it began with, and leaves that
    memory for the real choice (speed only), also when it is stopped half-way."""
    cb = load_codebook()
    decoder = Decoder(cache_size=0)
    for i, (center, mirror, sensed, w) in enumerate(_flight(0)):
        ready = candidates(cb, center, mirror, decoder, sensed)
        before = tuple(a.tobytes() for a in decoder.checkpoint())
        steps = decode_all(ready, decoder)
        for n, _ in enumerate(steps):
            if i % 2 and n == 3:  # stopped half-way on odd ticks
                break
        steps.close()
        assert tuple(a.tobytes() for a in decoder.checkpoint()) == before
        got = choose_from(ready, decoder, sensed, w, 0.0005)
        mirror.add_rows(got.blocks, got.levels)
