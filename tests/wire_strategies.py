"""Hypothesis strategies for every wire message over its whole valid range (shared by the tests)."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from protocol import control
from protocol.codebook import Codebook, Template, load_codebook
from protocol.config import MAX_RUN_CELLS, MODES, RunConfig
from protocol.messages import MAX_BLOCKS, MAX_INDEX_BITS, MAX_MAP_SIDE, MOVES, Abstraction, Path
from protocol.quantize import MAX_VALUE_BITS

DEFAULT = load_codebook("default")
RUN_ID = st.from_regex(r"[A-Za-z0-9_.\-]{1,64}", fullmatch=True)
TEXT = st.text(max_size=control.MAX_TEXT)  # hypothesis never draws lone surrogates by default


@st.composite
def abstractions(
    draw: st.DrawFn, max_levels: int = MAX_BLOCKS
) -> tuple[Abstraction, int, int, int]:
    """An Abstraction with its widths ``n_i``, ``n_m`` and a codebook size that admits its θ."""
    n_i = draw(st.integers(0, MAX_INDEX_BITS))
    n_m = draw(st.integers(1, MAX_VALUE_BITS))
    n_templates = draw(st.integers(1, 1 << n_i))
    theta = draw(st.integers(0, n_templates - 1))
    levels = draw(st.lists(st.integers(0, (1 << n_m) - 1), max_size=max_levels))
    return Abstraction(theta, tuple(levels)), n_i, n_m, n_templates


@st.composite
def shapes(draw: st.DrawFn, max_side: int = MAX_MAP_SIDE) -> tuple[int, int]:
    side = st.one_of(st.integers(1, 64), st.integers(1, max_side))
    return (draw(side), draw(side))


@st.composite
def paths(draw: st.DrawFn, max_moves: int = 300) -> tuple[Path, tuple[int, int]]:
    """A Path that stays inside its map: drawn moves that would leave the map are dropped."""
    shape = draw(shapes())
    r = draw(st.integers(0, shape[0] - 1))
    c = draw(st.integers(0, shape[1] - 1))
    start = (r, c)
    moves = []
    for m in draw(st.lists(st.integers(0, 3), max_size=max_moves)):
        nr, nc = r + MOVES[m][0], c + MOVES[m][1]
        if 0 <= nr < shape[0] and 0 <= nc < shape[1]:
            moves.append(m)
            r, c = nr, nc
    return Path(start, tuple(moves)), shape


@st.composite
def codebooks(draw: st.DrawFn) -> Codebook:
    """A small random codebook: each template a partition of a random subset of the window."""
    window = draw(st.sampled_from([1, 3, 5, 7]))
    cells = [(r, c) for r in range(window) for c in range(window)]
    templates = []
    for i in range(draw(st.integers(1, 4))):
        chosen = draw(st.lists(st.sampled_from(cells), min_size=1, unique=True))
        cuts = sorted(draw(st.sets(st.integers(1, len(chosen)), max_size=4)) | {len(chosen)})
        blocks, lo = [], 0
        for hi in cuts:
            blocks.append(np.array(chosen[lo:hi], dtype=np.int64).reshape(-1, 2))
            lo = hi
        templates.append(Template(f"t{i}", tuple(blocks), draw(st.text(max_size=20))))
    return Codebook(window, tuple(templates))


def _cell(shape: tuple[int, int]) -> st.SearchStrategy[tuple[int, int]]:
    return st.tuples(st.integers(0, shape[0] - 1), st.integers(0, shape[1] - 1))


def _finite(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


@st.composite
def configs(draw: st.DrawFn) -> RunConfig:
    shape = draw(shapes().filter(lambda s: s[0] * s[1] <= MAX_RUN_CELLS))  # a run's map
    codebook = draw(st.one_of(st.just(DEFAULT), codebooks()))
    return RunConfig(
        shape=shape,
        mode=draw(st.sampled_from(MODES)),
        seeker_start=draw(_cell(shape)),
        goal=draw(_cell(shape)),
        seeker_window=draw(st.integers(0, 15)) * 2 + 1,
        supporter_route=tuple(draw(st.lists(_cell(shape), max_size=60))),
        supporter_window=codebook.window,
        a=draw(_finite(0.0, 1e6)),
        epsilon=draw(st.floats(0.0, 1.0)),
        sigma=draw(_finite(1e-6, 1e6)),
        n_m=draw(st.integers(1, MAX_VALUE_BITS)),
        lambda0=draw(_finite(0.0, 1e6)),
        codebook=codebook,
    )


TICK = st.integers(0, control.MAX_TICK)
CELL = st.tuples(st.integers(0, MAX_MAP_SIDE - 1), st.integers(0, MAX_MAP_SIDE - 1))
hellos = st.builds(control.Hello, RUN_ID, st.sampled_from(control.ROLES), configs())
senses = st.builds(
    control.Sense,
    TICK,
    CELL,
    st.lists(st.floats(0.0, 1.0), max_size=control.MAX_WINDOW_VALUES).map(tuple),
)
moves = st.builds(control.Move, TICK, st.integers(0, 3))
ends = st.builds(
    control.End, TICK, st.booleans(), TICK, st.floats(0.0, allow_nan=False, allow_infinity=False)
)
aborts = st.builds(control.Abort, TEXT)
counter_names = st.text(min_size=1, max_size=control.MAX_COUNTER_NAME)
reports = st.builds(
    control.Report,
    st.sampled_from(control.ROLES),
    st.dictionaries(
        counter_names, st.integers(0, control.MAX_COUNTER), max_size=control.MAX_COUNTERS
    ),
)
sim_messages = st.one_of(hellos, senses, moves, ends, aborts, reports)
