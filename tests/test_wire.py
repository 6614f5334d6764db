"""The wire syntax (docs/protocol.md): round trips over the whole valid range, and misuse.

Bit-packed encodings are also compared with an independent reference packer written from the
specification (a string of '0'/'1', MSB first, zero-padded), so a change of bit order, width or
padding fails here even if encoder and decoder change together.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import control
from protocol.bits import MAX_FIELD_BITS, BitReader, BitWriter
from protocol.config import RunConfig
from protocol.errors import DecodeError, EncodeError
from protocol.messages import (
    MAX_ABSTRACTION_BYTES,
    MAX_BLOCKS,
    MAX_INDEX_BITS,
    MAX_PATH_BYTES,
    MAX_PATH_MOVES,
    PATH_COUNT_BITS,
    Abstraction,
    Path,
    abstraction_bits,
    coord_bits,
    decode_abstraction,
    decode_cells,
    decode_path,
    encode_abstraction,
    encode_cells,
    encode_path,
    path_bits,
)
from tests.wire_strategies import (
    DEFAULT,
    aborts,
    abstractions,
    ends,
    hellos,
    moves,
    paths,
    reports,
    senses,
)


def reference_pack(fields: list[tuple[int, int]]) -> tuple[bytes, int]:
    """(value, width) fields, MSB first, zero-padded to a byte: the spec's rule, done naively."""
    bits = "".join(format(v, f"0{w}b") for v, w in fields if w)
    n = len(bits)
    bits += "0" * (-n % 8)
    return bytes(int(bits[i : i + 8], 2) for i in range(0, len(bits), 8)), n


# ---- bits ----------------------------------------------------------------------------------


@given(
    st.lists(
        st.integers(0, MAX_FIELD_BITS).flatmap(
            lambda w: st.tuples(st.integers(0, (1 << w) - 1), st.just(w))
        )
    )
)
def test_bit_fields_round_trip_msb_first(fields: list[tuple[int, int]]) -> None:
    w = BitWriter()
    for value, width in fields:
        w.write(value, width)
    assert (w.to_bytes(), w.bits) == reference_pack(fields)
    r = BitReader(w.to_bytes())
    assert [r.read(width) for _, width in fields] == [v for v, _ in fields]
    r.finish()


@given(st.integers(1, 62), st.lists(st.integers(0, 3), max_size=50), st.integers(0, 7))
def test_read_array_equals_repeated_reads(width: int, seed: list[int], offset: int) -> None:
    values = [(v * 0x9E3779B97F4A7C15) % (1 << width) for v in seed]
    data, _ = reference_pack([(0, offset)] + [(v, width) for v in values])
    r = BitReader(data)
    r.read(offset)
    assert r.read_array(width, len(values)).tolist() == values


@given(
    st.integers(0, 62),
    st.lists(st.integers(0, 2**62), max_size=60),
    st.integers(0, 70),
    st.integers(0, 70),
)
def test_write_array_equals_repeated_writes(
    width: int, seed: list[int], before: int, after: int
) -> None:
    """Between other fields, at any bit offset: the bytes of one write per value."""
    values = [v % (1 << width) for v in seed]
    head, tail = (1 << before) - 1 if before <= 64 else 0, 0
    w = BitWriter()
    w.write(head, min(before, 64))
    w.write_array(np.array(values, dtype=np.int64), width)
    w.write(tail, min(after, 64))
    fields = [(head, min(before, 64))] + [(v, width) for v in values] + [(tail, min(after, 64))]
    assert (w.to_bytes(), w.bits) == reference_pack(fields)


@pytest.mark.parametrize(
    ("values", "width"), [([0, 4], 2), ([-1], 3), ([1], 0), ([1.0], 4), ([True], 1), ([0], 63)]
)
def test_write_array_refuses_what_does_not_fit(values: list[Any], width: int) -> None:
    with pytest.raises(EncodeError):
        BitWriter().write_array(np.array(values), width)


@pytest.mark.parametrize(
    ("value", "width"), [(2, 1), (-1, 4), (16, 4), (1, 65), (0, -1), (True, 4), (1.0, 4)]
)
def test_bit_writer_refuses_what_does_not_fit(value: Any, width: int) -> None:
    with pytest.raises(EncodeError):
        BitWriter().write(value, width)


def test_bit_reader_refuses_padding_and_leftovers() -> None:
    r = BitReader(b"\x51")
    r.read(4)
    with pytest.raises(DecodeError, match="non-zero padding"):
        r.finish()
    with pytest.raises(DecodeError, match="too long"):
        BitReader(b"\x00\x00").finish()
    with pytest.raises(DecodeError, match="too short"):
        BitReader(b"\x00").read(9)


# ---- Abstraction and Cells -----------------------------------------------------------------


@given(abstractions())
def test_abstraction_round_trip(case: tuple[Abstraction, int, int, int]) -> None:
    m, n_i, n_m, n_templates = case
    payload, bits = encode_abstraction(m, n_i, n_m, n_templates)
    assert (payload, bits) == reference_pack([(m.theta, n_i)] + [(q, n_m) for q in m.levels])
    assert bits == abstraction_bits(len(m.levels), n_i, n_m) == len(m.levels) * n_m + n_i
    assert len(payload) == math.ceil(bits / 8)
    assert decode_abstraction(payload, n_i, n_m, n_templates, lambda _t: len(m.levels)) == m


@given(
    st.integers(1, 32).flatmap(
        lambda n: st.tuples(st.just(n), st.lists(st.integers(0, (1 << n) - 1)))
    )
)
def test_cells_are_the_full_resolution_abstraction(case: tuple[int, list[int]]) -> None:
    n_m, levels = case
    payload, bits = encode_cells(levels, n_m)
    assert (payload, bits) == encode_abstraction(Abstraction(0, tuple(levels)), 0, n_m)
    assert (payload, bits) == reference_pack([(q, n_m) for q in levels])
    assert decode_cells(payload, n_m, len(levels)) == tuple(levels)


def test_largest_abstraction() -> None:
    m = Abstraction(255, tuple(range((1 << 32) - MAX_BLOCKS, 1 << 32)))
    payload, bits = encode_abstraction(m, MAX_INDEX_BITS, 32)
    assert len(payload) == MAX_ABSTRACTION_BYTES and bits == 8 + 32 * MAX_BLOCKS
    assert decode_abstraction(payload, 8, 32, 256, lambda _t: MAX_BLOCKS) == m


def test_numpy_values_are_accepted_and_normalised() -> None:
    m = Abstraction(np.int64(3), np.array([1, 2], dtype=np.int64))  # type: ignore[arg-type]
    assert m == Abstraction(3, (1, 2)) and type(m.levels[0]) is int


@pytest.mark.parametrize(
    "make",
    [
        lambda: Abstraction(-1, ()),
        lambda: Abstraction(256, ()),
        lambda: Abstraction(True, ()),
        lambda: Abstraction(0, (1.5,)),  # type: ignore[arg-type]
        lambda: Abstraction(0, (-1,)),
        lambda: Abstraction(0, "ab"),  # type: ignore[arg-type]
        lambda: Abstraction(0, (0,) * (MAX_BLOCKS + 1)),
        lambda: encode_abstraction(Abstraction(16, ()), 4, 12),
        lambda: encode_abstraction(Abstraction(10, ()), 4, 12, n_templates=10),
        lambda: encode_abstraction(Abstraction(0, (4096,)), 4, 12),
        lambda: encode_abstraction(Abstraction(0, ()), 4, 0),
        lambda: encode_abstraction(Abstraction(0, ()), 4, 33),
        lambda: encode_abstraction(Abstraction(0, ()), 9, 12),
        lambda: encode_abstraction(Abstraction(0, ()), -1, 12),
        lambda: encode_cells([1 << 12], 12),
    ],
)
def test_invalid_abstractions_raise_encode_error(make: Callable[[], object]) -> None:
    with pytest.raises(EncodeError):
        make()


@pytest.mark.parametrize(
    ("data", "n_i", "n_m", "n_templates", "k_of", "needle"),
    [
        (b"\x50", 4, 12, 17, lambda t: 0, "n_templates"),
        (b"\x50", 9, 12, 10, lambda t: 0, "n_i"),
        (b"\x50", 4, 0, 10, lambda t: 0, "n_m"),
        (b"\x50", 4, 12, 10, lambda t: 1 // 0, "k_of"),
        (b"\x50", 4, 12, 10, lambda t: -1, "k_of"),
        (b"\x50", 4, 12, 10, lambda t: MAX_BLOCKS + 1, "k_of"),
        (b"\xa0", 4, 12, 10, lambda t: 0, "theta = 10"),
        (b"\x50\x00", 4, 12, 10, lambda t: 0, "expected 1 bytes"),
        (b"\x00" * (MAX_ABSTRACTION_BYTES + 1), 4, 12, 10, lambda t: 0, "MAX_ABSTRACTION_BYTES"),
        ("50", 4, 12, 10, lambda t: 0, "bytes"),
    ],
)
def test_abstraction_decode_errors(
    data: Any, n_i: int, n_m: int, n_templates: int, k_of: Any, needle: str
) -> None:
    with pytest.raises(DecodeError, match=needle):
        decode_abstraction(data, n_i, n_m, n_templates, k_of)


# ---- Path ----------------------------------------------------------------------------------


@given(paths())
def test_path_round_trip(case: tuple[Path, tuple[int, int]]) -> None:
    m, shape = case
    payload, bits = encode_path(m, shape)
    fields = [(m.start[0], coord_bits(shape[0])), (m.start[1], coord_bits(shape[1]))]
    fields += [(len(m.moves), PATH_COUNT_BITS)] + [(mv, 2) for mv in m.moves]
    assert (payload, bits) == reference_pack(fields)
    assert bits == path_bits(m, shape)
    assert decode_path(payload, shape) == m


def test_longest_path_by_construction() -> None:
    loop = (3, 1, 2, 0)  # RIGHT DOWN LEFT UP on a 2x2 map
    m = Path((0, 0), (loop * MAX_PATH_MOVES)[:MAX_PATH_MOVES])
    payload, bits = encode_path(m, (2, 2))
    assert bits == 1 + 1 + 16 + 2 * MAX_PATH_MOVES and len(payload) == math.ceil(bits / 8)
    assert decode_path(payload, (2, 2)) == m
    assert len(encode_path(Path((0, 0), m.moves), (1 << 15, 1 << 15))[0]) == MAX_PATH_BYTES
    with pytest.raises(EncodeError, match="MAX_PATH_MOVES"):
        Path((0, 0), (loop * MAX_PATH_MOVES)[: MAX_PATH_MOVES + 1])


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda: Path((0, 0), (4,)), "move 0"),
        (lambda: Path((0, 0), (0, -1)), "move 1"),
        (lambda: Path((-1, 0), ()), "start"),
        (lambda: Path((0,), ()), "start"),  # type: ignore[arg-type]
        (lambda: Path((0, 0), "0123"), "moves"),  # type: ignore[arg-type]
        (lambda: encode_path(Path((0, 0), (3, 3, 0)), (5, 5)), r"move 2 \(UP\) leaves"),
        (lambda: encode_path(Path((4, 4), (1,)), (5, 5)), r"move 0 \(DOWN\) leaves"),
        (lambda: encode_path(Path((5, 0), ()), (5, 5)), "outside"),
        (lambda: encode_path(Path((0, 0), ()), (0, 5)), "shape"),
        (lambda: encode_path(Path((0, 0), ()), (1 << 15 + 1, 5)), "shape"),
    ],
)
def test_invalid_paths_raise_encode_error(make: Callable[[], object], needle: str) -> None:
    with pytest.raises(EncodeError, match=needle):
        make()


def _raw_path(
    shape: tuple[int, int], start: tuple[int, int], moves: list[int], count: int | None = None
) -> bytes:
    fields = [(start[0], coord_bits(shape[0])), (start[1], coord_bits(shape[1]))]
    fields += [(len(moves) if count is None else count, 16)] + [(m, 2) for m in moves]
    return reference_pack(fields)[0]


@pytest.mark.parametrize(
    ("data", "shape", "needle"),
    [
        (_raw_path((5, 5), (0, 0), [3, 0]), (5, 5), r"path move 1 \(UP\) leaves the 5x5 map"),
        (_raw_path((5, 5), (4, 4), [2, 2, 2, 2, 2]), (5, 5), r"path move 4 \(LEFT\)"),
        (_raw_path((5, 5), (5, 0), []), (5, 5), "start"),
        (_raw_path((5, 5), (0, 0), [3], count=2), (5, 5), "is 4 bytes, got 3"),
        (_raw_path((5, 5), (0, 0), [], count=MAX_PATH_MOVES), (5, 5), "got 3"),
        (_raw_path((5, 5), (0, 0), [3]) + b"\x00", (5, 5), "got 4"),
        (b"\x00" * (MAX_PATH_BYTES + 1), (5, 5), "MAX_PATH_BYTES"),
        (b"\x00\x00\x00", (0, 5), "shape"),
        (b"\x00\x00\x00", "ab", "shape"),
    ],
)
def test_path_decode_errors(data: bytes, shape: Any, needle: str) -> None:
    with pytest.raises(DecodeError, match=needle):
        decode_path(data, shape)


# ---- simulation plane ----------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(hellos)
def test_hello_round_trip(m: control.Hello) -> None:
    assert control.decode(control.encode(m)) == m


@pytest.mark.parametrize(
    "strategy",
    [senses, moves, ends, aborts, reports],
    ids=["sense", "move", "end", "abort", "report"],
)
@settings(deadline=None)
@given(data=st.data())
def test_sim_round_trip(
    strategy: st.SearchStrategy[control.SimMessage], data: st.DataObject
) -> None:
    m = data.draw(strategy)
    assert control.decode(control.encode(m)) == m


def _config(**changes: Any) -> RunConfig:
    base: dict[str, Any] = dict(
        shape=(12, 12), mode="as", seeker_start=(1, 1), goal=(10, 10), seeker_window=3,
        supporter_route=((5, 5),), supporter_window=7, a=0.025, epsilon=0.501, sigma=3.33, n_m=12,
        lambda0=0.001, codebook=DEFAULT,
    )  # fmt: skip
    return RunConfig(**(base | changes))


@pytest.mark.parametrize(
    "make",
    [
        lambda: control.Hello("a/b", "seeker", _config()),
        lambda: control.Hello("", "seeker", _config()),
        lambda: control.Hello("run\n", "seeker", _config()),
        lambda: control.Hello("x" * 65, "seeker", _config()),
        lambda: control.Hello("r", "world", _config()),
        lambda: control.Hello("r", "seeker", _config(), version=-1),
        lambda: control.Hello("r", "seeker", _config(supporter_window=5)),
        lambda: control.Hello("r", "seeker", _config(seeker_window=4)),
        lambda: control.Hello("r", "seeker", _config(goal=(12, 0))),
        lambda: control.Hello("r", "seeker", _config(supporter_route=((0, 0), (0, -1)))),
        lambda: control.Hello("r", "seeker", _config(shape=(0, 12))),
        lambda: control.Hello("r", "seeker", _config(sigma=0.0)),
        lambda: control.Hello("r", "seeker", _config(epsilon=1.5)),
        lambda: control.Hello("r", "seeker", _config(a=float("nan"))),
        lambda: control.Hello("r", "seeker", _config(n_m=33)),
        lambda: control.Sense(0, (0, 0), (1.5,)),
        lambda: control.Sense(0, (0, 0), (float("nan"),)),
        lambda: control.Sense(0, (0, 0), ("0.5",)),  # type: ignore[arg-type]
        lambda: control.Sense(0, (0, 0), (0.5,) * (control.MAX_WINDOW_VALUES + 1)),
        lambda: control.Sense(-1, (0, 0), ()),
        lambda: control.Sense(0, (0, 1 << 15), ()),
        lambda: control.Move(0, 4),
        lambda: control.Move(control.MAX_TICK + 1, 0),
        lambda: control.End(0, 1, 0, 0.0),  # type: ignore[arg-type]
        lambda: control.End(0, True, 0, -1.0),
        lambda: control.End(0, True, 0, float("inf")),
        lambda: control.Abort(5),  # type: ignore[arg-type]
        lambda: control.Report("world", {}),
        lambda: control.Report("seeker", {"x": -1}),
        lambda: control.Report("seeker", {"x" * 65: 1}),
        lambda: control.Report("seeker", {f"c{i}": i for i in range(control.MAX_COUNTERS + 1)}),
        lambda: control.encode("hello"),  # type: ignore[arg-type]
    ],
)
def test_invalid_sim_messages_raise_encode_error(make: Callable[[], object]) -> None:
    with pytest.raises(EncodeError):
        make()


def test_abort_reason_is_cut_to_max_text() -> None:
    m = control.Abort("x" * (control.MAX_TEXT + 5))
    assert m.reason == "x" * control.MAX_TEXT and control.decode(control.encode(m)) == m


def _pack(doc: Any) -> bytes:
    return msgpack.packb(doc, use_bin_type=True)


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        (_pack({"t": "move", "tick": 1, "move": 2, "extra": 0}), "unknown fields"),
        (_pack({"t": "move", "tick": 1}), "missing fields"),
        (_pack({"t": "move", "tick": 1.0, "move": 2}), "move.tick must be an integer"),
        (_pack({"t": "move", "tick": True, "move": 2}), "move.tick must be an integer"),
        (_pack({"t": "move", "tick": 1, "move": 4}), r"move.move = 4 is outside \[0, 3\]"),
        (_pack({"t": "end", "tick": 1, "reached": 1, "steps": 1, "cost": 1.0}), "boolean"),
        (_pack({"t": "abort", "reason": "x" * (control.MAX_TEXT + 1)}), "at most 1024"),
        (_pack({"t": "sense", "tick": 0, "pos": [0, 0], "values": [0.5, "a"]}), r"values\[1\]"),
        (_pack({"t": "report", "role": "seeker", "tcp": {"a": -1}}), "report.tcp"),
        (
            _pack({"t": "hello", "v": 2, "run": "r", "role": "seeker", "config": {}}),
            "protocol version 2 is not supported",
        ),
        (_pack({"t": "nope"}), "unknown message type"),
        (_pack([1, 2]), "msgpack map"),
        (b"\xc1", "not a msgpack message"),
        (_pack({"t": "move", "tick": 1, "move": 2}) + b"\x00", "not a msgpack message"),
        (b"\x00" * (control.MAX_SIM_MESSAGE_BYTES + 1), "MAX_SIM_MESSAGE_BYTES"),
        (b"\xdd\xff\xff\xff\xff", "not a msgpack message"),  # an array claiming 2**32 - 1 items
    ],
)
def test_sim_decode_errors(data: bytes, needle: str) -> None:
    with pytest.raises(DecodeError, match=needle):
        control.decode(data)


def test_hello_config_is_validated_on_decode() -> None:
    doc = msgpack.unpackb(control.encode(control.Hello("r", "seeker", _config())))
    for key, value, needle in [
        ("sigma", 0, "config.sigma"),
        ("goal", [12, 0], "config.goal"),
        ("supporter_window", 5, "supporter window"),
        ("mode", "x", "config.mode"),
        ("shape", [4096, 4096], "MAX_RUN_CELLS"),  # a robot would allocate gigabytes
        ("shape", [2049, 2048], "MAX_RUN_CELLS"),
        ("codebook", {"format": "commap-codebook/1", "window": 7, "templates": []}, "templates"),
    ]:
        bad = doc | {"config": doc["config"] | {key: value}}
        with pytest.raises(DecodeError, match=needle):
            control.decode(_pack(bad))


def test_numbers_may_travel_as_integers() -> None:
    m = control.decode(_pack({"t": "end", "tick": 3, "reached": False, "steps": 3, "cost": 2}))
    assert m == control.End(3, False, 3, 2.0)


def test_sense_checked_against_the_receivers_window() -> None:
    payload = control.encode(control.Sense(0, (0, 0), (0.5,) * 4))
    assert isinstance(control.decode(payload, shape=(10, 10), window=3), control.Sense)
    with pytest.raises(DecodeError, match="has 9 in-map cells"):
        control.decode(
            control.encode(control.Sense(0, (5, 5), (0.5,) * 4)), shape=(10, 10), window=3
        )
    with pytest.raises(DecodeError, match="outside the 10x10 map"):
        control.decode(control.encode(control.Sense(0, (10, 0), ())), shape=(10, 10), window=3)


def test_write_array_names_a_huge_unsigned_value_as_given() -> None:
    with pytest.raises(EncodeError, match="value 9223372036854775808 "):
        BitWriter().write_array(np.array([2**63], dtype=np.uint64), 8)
