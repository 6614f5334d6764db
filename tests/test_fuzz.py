"""The fuzz invariant of every decoder (DESIGN.md §8, STYLE.md habit 3).

Arbitrary bytes — random, or a valid encoding truncated, extended, spliced or with flipped bits —
either decode to a valid message or raise ``DecodeError``: never any other exception, never an
allocation that grows with what a field *claims* rather than with the bytes received. A decoded
bit-packed message must also re-encode to exactly the bytes received (the encoding is canonical).

The examples of the tests in this file add up to ``sum(EXAMPLES.values())`` >= 10,000.
"""

from __future__ import annotations

import tracemalloc
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol import control
from protocol.codebook import Codebook, full_resolution
from protocol.errors import DecodeError
from protocol.messages import (
    Abstraction,
    decode_abstraction,
    decode_path,
    encode_abstraction,
    encode_path,
)
from protocol.window import window_cells
from tests.wire_strategies import DEFAULT, paths, sim_messages

EXAMPLES = {  # cheap generators get more examples, so the file stays well under a minute
    "abstraction_bytes": 2500,
    "abstraction_mutations": 1200,
    "path_bytes": 2500,
    "path_mutations": 1000,
    "sim_bytes": 2000,
    "sim_documents": 800,
    "sim_mutations": 1000,
}
# the largest allocation a decode may make: a constant plus a multiple of the bytes received
ALLOC_BASE, ALLOC_PER_BYTE = 512 * 1024, 256


def fuzz(name: str) -> Callable[[Any], Any]:
    return settings(
        max_examples=EXAMPLES[name],
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


def test_the_fuzz_runs_at_least_ten_thousand_examples() -> None:
    assert sum(EXAMPLES.values()) >= 10_000


@contextmanager
def bounded(data: bytes) -> Iterator[None]:
    """Fail if the block allocates more than the bound for ``len(data)`` bytes of input."""
    tracemalloc.start()
    try:
        yield
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    limit = ALLOC_BASE + ALLOC_PER_BYTE * len(data)
    assert peak <= limit, f"decoding {len(data)} bytes allocated {peak} bytes (limit {limit})"


@st.composite
def mutated(draw: st.DrawFn, data: bytes) -> bytes:
    """``data`` after 1–3 of: truncate, extend, insert, flip bits, overwrite a byte."""
    out = bytearray(data)
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["truncate", "extend", "insert", "flip", "overwrite"]))
        if op == "truncate":
            del out[draw(st.integers(0, len(out))) :]
        elif op == "extend":
            out += draw(st.binary(min_size=1, max_size=16))
        elif op == "insert":
            i = draw(st.integers(0, len(out)))
            out[i:i] = draw(st.binary(min_size=1, max_size=8))
        elif out and op == "flip":
            for bit in draw(st.lists(st.integers(0, 8 * len(out) - 1), min_size=1, max_size=8)):
                out[bit // 8] ^= 0x80 >> (bit % 8)
        elif out:
            out[draw(st.integers(0, len(out) - 1))] = draw(st.integers(0, 255))
    return bytes(out)


# ---- Abstraction / Cells -------------------------------------------------------------------

SHAPE = (12, 12)


def _known(center: tuple[int, int], size: int) -> np.ndarray:
    known = np.zeros(SHAPE[0] * SHAPE[1], dtype=bool)
    known[window_cells(center, size, SHAPE)] = True
    return known


# (codebook, n_m, Supporter position, what the Seeker knows): k_θ differs with θ and context
CONTEXTS: list[tuple[Codebook, int, tuple[int, int], np.ndarray]] = [
    (DEFAULT, 12, (6, 6), _known((6, 7), 5)),
    (DEFAULT, 5, (0, 11), _known((1, 10), 3)),
    (DEFAULT, 32, (11, 0), _known((0, 0), 1)),
    (full_resolution(7), 12, (6, 6), _known((5, 5), 3)),
    (full_resolution(7), 3, (0, 0), _known((11, 11), 3)),
]


def _decode_abstraction(ctx: int, data: bytes) -> Abstraction:
    cb, n_m, center, known = CONTEXTS[ctx]

    def k_of(theta: int) -> int:
        return len(cb.sent_blocks(theta, center, SHAPE, known))

    return decode_abstraction(data, cb.index_bits, n_m, len(cb), k_of)


def check_abstraction(ctx: int, data: bytes) -> None:
    try:
        with bounded(data):
            m = _decode_abstraction(ctx, data)
    except DecodeError:
        return
    cb, n_m, _, _ = CONTEXTS[ctx]
    assert encode_abstraction(m, cb.index_bits, n_m, len(cb))[0] == data


@st.composite
def valid_abstraction(draw: st.DrawFn) -> tuple[int, bytes]:
    ctx = draw(st.integers(0, len(CONTEXTS) - 1))
    cb, n_m, center, known = CONTEXTS[ctx]
    theta = draw(st.integers(0, len(cb) - 1))
    k = len(cb.sent_blocks(theta, center, SHAPE, known))
    rng = np.random.default_rng(draw(st.integers(0, 2**32)))  # cheaper than drawing k levels
    levels = tuple(int(q) for q in rng.integers(0, 1 << n_m, size=k, dtype=np.int64))
    return ctx, encode_abstraction(Abstraction(theta, levels), cb.index_bits, n_m)[0]


@fuzz("abstraction_bytes")
@given(st.integers(0, len(CONTEXTS) - 1), st.binary(max_size=300))
def test_abstraction_arbitrary_bytes(ctx: int, data: bytes) -> None:
    check_abstraction(ctx, data)


@fuzz("abstraction_mutations")
@given(valid_abstraction(), st.data())
def test_abstraction_mutations(valid: tuple[int, bytes], data: st.DataObject) -> None:
    ctx, payload = valid
    assert _decode_abstraction(ctx, payload) is not None
    check_abstraction(ctx, data.draw(mutated(payload)))


# ---- Path ----------------------------------------------------------------------------------

PATH_SHAPES = [(1, 1), (2, 3), (20, 37), (30, 30), (256, 256), (1 << 15, 1 << 15)]


def check_path(shape: tuple[int, int], data: bytes) -> None:
    try:
        with bounded(data):
            m = decode_path(data, shape)
    except DecodeError:
        return
    assert encode_path(m, shape)[0] == data


@fuzz("path_bytes")
@given(st.sampled_from(PATH_SHAPES), st.binary(max_size=300))
def test_path_arbitrary_bytes(shape: tuple[int, int], data: bytes) -> None:
    check_path(shape, data)


@fuzz("path_mutations")
@given(paths(max_moves=200), st.data())
def test_path_mutations(valid: Any, data: st.DataObject) -> None:
    m, shape = valid
    check_path(shape, data.draw(mutated(encode_path(m, shape)[0])))


# ---- simulation plane ----------------------------------------------------------------------


def check_sim(data: bytes, context: dict[str, Any] | None = None) -> None:
    try:
        with bounded(data):
            m = control.decode(data, **(context or {}))
    except DecodeError:
        return
    assert isinstance(
        m,
        control.Hello | control.Sense | control.Move | control.End | control.Abort | control.Report,
    )
    assert control.decode(control.encode(m)) == m


SENSE_CONTEXT = {"shape": (12, 12), "window": 3}


@fuzz("sim_bytes")
@given(st.binary(max_size=300), st.booleans())
def test_sim_arbitrary_bytes(data: bytes, with_context: bool) -> None:
    check_sim(data, SENSE_CONTEXT if with_context else None)


_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(1 << 63), (1 << 64) - 1),
    st.floats(),
    st.text(max_size=20),
    st.binary(max_size=8),
)
_values = st.recursive(
    _scalars,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=10,
)
_field_names = st.sampled_from(
    [
        "tick",
        "pos",
        "values",
        "move",
        "reached",
        "steps",
        "cost",
        "reason",
        "role",
        "tcp",
        "v",
        "run",
        "config",
    ]
)


@st.composite
def documents(draw: st.DrawFn) -> bytes:
    """msgpack maps that look like messages: a known "t" and known field names, any values."""
    doc: dict[str, Any] = {
        "t": draw(st.sampled_from(["hello", "sense", "move", "end", "abort", "report", "x"]))
    }
    doc.update(draw(st.dictionaries(_field_names, _values, max_size=6)))
    return msgpack.packb(doc, use_bin_type=True)


@fuzz("sim_documents")
@given(documents(), st.booleans())
def test_sim_structured_documents(data: bytes, with_context: bool) -> None:
    check_sim(data, SENSE_CONTEXT if with_context else None)


@fuzz("sim_mutations")
@given(sim_messages, st.data())
def test_sim_mutations(m: control.SimMessage, data: st.DataObject) -> None:
    check_sim(data.draw(mutated(control.encode(m))))


@pytest.mark.parametrize(
    "data",
    [
        b"\xdd\xff\xff\xff\xff",  # array32 claiming 2**32 - 1 items
        b"\xdf\xff\xff\xff\xff",  # map32 claiming 2**32 - 1 entries
        b"\xdb\xff\xff\xff\xff",  # str32 claiming 4 GiB
        b"\x91" * 100_000,  # deeply nested arrays
    ],
)
def test_claimed_sizes_allocate_nothing(data: bytes) -> None:
    check_sim(data)
    with pytest.raises(DecodeError):
        control.decode(data)
