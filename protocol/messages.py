"""Robot-to-robot messages, bit-packed (the bandwidth the paper accounts for).

Every payload is MSB-first and zero-padded to a whole byte (:mod:`protocol.bits`); the normative
description is ``docs/protocol.md``.

Abstraction (Supporter → Seeker, AS strategy)::

    field     width        meaning
    theta     n_i          template index in the codebook, < |Θ|
    level[j]  n_m each     quantized mean of the j-th *sent* block, in template block order
    padding   0..7         zero bits

    n_θ = k_θ·n_m + n_i bits; payload = ceil(n_θ / 8) bytes. k_θ is not sent: both sides derive
    it from the codebook, the window position and what the Seeker knows
    (:meth:`protocol.codebook.Codebook.sent_blocks`), which the decoder gets as ``k_of(theta)``.

Cells (Supporter → Seeker, FI strategy) is the Abstraction of the one-template, full-resolution
codebook: ``n_i = 0``, so it is just ``level[j]`` (n_m bits each) of the window's in-map cells the
Seeker does not know yet, row-major (increasing flat map index). ``encode_cells`` /
``decode_cells`` are thin names for that case.

Path (Seeker → Supporter)::

    row, col  coord_bits(rows), coord_bits(cols)   start cell (the Seeker's position)
    count     16                                   number of moves, <= MAX_PATH_MOVES
    move[j]   2 each                               0 UP, 1 DOWN, 2 LEFT, 3 RIGHT
    padding   0..7                                 zero bits

Messages validate their fields on construction (``EncodeError``); encoders check the widths and
the map; decoders raise ``DecodeError`` and nothing else, whatever the bytes.
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .bits import BitReader, BitWriter
from .errors import DecodeError, EncodeError, ProtocolError
from .grid import MOVE_NAMES, MOVES
from .quantize import MAX_VALUE_BITS, check_value_bits

MAX_PATH_MOVES = (1 << 16) - 1
PATH_COUNT_BITS = 16
MOVE_BITS = 2
MAX_BLOCKS = 4096  # values in one abstraction (a 31x31 window has 961 cells)
MAX_INDEX_BITS = 8  # n_i: a codebook holds at most 256 templates
MAX_MAP_SIDE = 1 << 15  # rows, columns of a map
MAX_ABSTRACTION_BYTES = (MAX_INDEX_BITS + MAX_BLOCKS * MAX_VALUE_BITS + 7) // 8
MAX_PATH_BYTES = (2 * 15 + PATH_COUNT_BITS + MOVE_BITS * MAX_PATH_MOVES + 7) // 8

Cell = tuple[int, int]


def coord_bits(n: int) -> int:
    """Bits for a coordinate in ``[0, n)``: ``max(1, ceil(log2 n))``."""
    return max(1, (n - 1).bit_length())


def _int(v: Any, what: str) -> int:
    """``v`` as a plain int (numpy integers accepted, bools and everything else refused)."""
    if isinstance(v, bool):
        raise EncodeError(f"{what} must be an integer, got {v!r}")
    try:
        return operator.index(v)
    except TypeError:
        raise EncodeError(f"{what} must be an integer, got {v!r:.80}") from None


@dataclass(frozen=True, slots=True)
class Abstraction:
    """θ and the levels of the blocks it sends (also the FI Cells message, with θ = 0)."""

    theta: int
    levels: tuple[int, ...]

    def __post_init__(self) -> None:
        theta = _int(self.theta, "abstraction theta")
        if not 0 <= theta < (1 << MAX_INDEX_BITS):
            raise EncodeError(
                f"abstraction theta = {theta} is outside [0, {(1 << MAX_INDEX_BITS) - 1}]"
            )
        if isinstance(self.levels, str | bytes) or not isinstance(
            self.levels, Sequence | np.ndarray
        ):
            raise EncodeError(
                f"abstraction levels must be a sequence of ints, got {self.levels!r:.80}"
            )
        if len(self.levels) > MAX_BLOCKS:
            raise EncodeError(
                f"abstraction of {len(self.levels)} values exceeds MAX_BLOCKS = {MAX_BLOCKS}"
            )
        lv = tuple(_int(q, f"abstraction level {j}") for j, q in enumerate(self.levels))
        bad = [j for j, q in enumerate(lv) if not 0 <= q < (1 << MAX_VALUE_BITS)]
        if bad:
            raise EncodeError(
                f"abstraction level {bad[0]} = {lv[bad[0]]} is outside [0, 2**{MAX_VALUE_BITS} - 1]"
            )
        object.__setattr__(self, "theta", theta)
        object.__setattr__(self, "levels", lv)


_MOVE_VALUES = frozenset(range(4))


@dataclass(frozen=True, slots=True)
class Path:
    """The Seeker's planned path: its start cell and the moves from there."""

    start: Cell
    moves: tuple[int, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.start, Sequence | np.ndarray) or len(self.start) != 2:
            raise EncodeError(f"path start must be (row, column), got {self.start!r:.80}")
        start = (_int(self.start[0], "path start row"), _int(self.start[1], "path start column"))
        if not (0 <= start[0] < MAX_MAP_SIDE and 0 <= start[1] < MAX_MAP_SIDE):
            raise EncodeError(f"path start {start} must be in [0, {MAX_MAP_SIDE}) on both axes")
        if isinstance(self.moves, str | bytes) or not isinstance(self.moves, Sequence | np.ndarray):
            raise EncodeError(f"path moves must be a sequence of ints, got {self.moves!r:.80}")
        if len(self.moves) > MAX_PATH_MOVES:
            raise EncodeError(
                f"path of {len(self.moves)} moves exceeds MAX_PATH_MOVES = {MAX_PATH_MOVES}; "
                "send a shorter prefix of the plan"
            )
        moves = tuple(self.moves)
        if set(map(type, moves)) <= {int} and set(moves) <= _MOVE_VALUES:
            object.__setattr__(self, "start", start)  # the common case, checked in C loops
            object.__setattr__(self, "moves", moves)
            return
        moves = tuple(_int(m, f"path move {j}") for j, m in enumerate(self.moves))
        bad = [j for j, m in enumerate(moves) if not 0 <= m <= 3]
        if bad:
            raise EncodeError(
                f"path move {bad[0]} = {moves[bad[0]]} must be 0 UP, 1 DOWN, 2 LEFT or 3 RIGHT"
            )
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "moves", moves)


# ---- Abstraction and Cells -----------------------------------------------------------------


def abstraction_bits(k: int, n_i: int, n_m: int) -> int:
    """``n_θ = k_θ·n_m + n_i`` (paper eq. ``bit_abstr``): bits of an abstraction before padding."""
    return k * n_m + n_i


def encode_abstraction(
    m: Abstraction, n_i: int, n_m: int, n_templates: int | None = None
) -> tuple[bytes, int]:
    """Payload and ``n_θ`` (bits before padding); ``EncodeError`` if a field does not fit."""
    if isinstance(n_m, bool) or not isinstance(n_m, int):
        raise EncodeError(f"n_m must be an int number of bits, got {n_m!r:.40}")
    check_value_bits(n_m)
    if isinstance(n_i, bool) or not isinstance(n_i, int) or not 0 <= n_i <= MAX_INDEX_BITS:
        raise EncodeError(f"n_i = {n_i!r} index bits is outside [0, {MAX_INDEX_BITS}]")
    if m.theta >> n_i or (n_templates is not None and not m.theta < n_templates):
        raise EncodeError(
            f"theta = {m.theta} does not name a template: it must be below min(2**n_i = "
            f"{1 << n_i}, n_templates = {n_templates})"
        )
    w = BitWriter()
    w.write(m.theta, n_i)
    for j, q in enumerate(m.levels):
        if q >> n_m:
            raise EncodeError(f"level {j} = {q} does not fit in n_m = {n_m} bits")
        w.write(q, n_m)
    return w.to_bytes(), w.bits


def _check_count(name: str, v: Any, lo: int, hi: int) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise DecodeError(f"decoder context: {name} = {v!r:.80} is outside [{lo}, {hi}]")


def decode_abstraction(
    data: bytes, n_i: int, n_m: int, n_templates: int, k_of: Callable[[int], int]
) -> Abstraction:
    """Decode an Abstraction; ``k_of(theta)`` says how many blocks that template sends now.

    Raises ``DecodeError`` (and nothing else) for a wrong length, a θ outside the codebook,
    non-zero padding or an invalid context.
    """
    try:
        return _decode_abstraction(data, n_i, n_m, n_templates, k_of)
    except DecodeError:
        raise
    except Exception as exn:  # a safety net: whatever the bytes, only DecodeError escapes
        raise DecodeError(f"invalid abstraction: {exn!r}") from exn


def _decode_abstraction(
    data: bytes, n_i: int, n_m: int, n_templates: int, k_of: Callable[[int], int]
) -> Abstraction:
    _check_count("n_m", n_m, 1, MAX_VALUE_BITS)
    _check_count("n_i", n_i, 0, MAX_INDEX_BITS)
    _check_count("n_templates", n_templates, 1, 1 << n_i)
    if not isinstance(data, bytes | bytearray | memoryview):
        raise DecodeError(f"an abstraction payload is bytes, got {type(data).__name__}")
    if len(data) > MAX_ABSTRACTION_BYTES:
        raise DecodeError(
            f"abstraction of {len(data)} bytes exceeds MAX_ABSTRACTION_BYTES = {MAX_ABSTRACTION_BYTES}"
        )
    r = BitReader(data)
    theta = r.read(n_i)
    if theta >= n_templates:
        raise DecodeError(f"theta = {theta} is outside the codebook of {n_templates} templates")
    try:
        k = k_of(theta)
    except Exception as exn:  # the caller's context must not leak a foreign exception
        raise DecodeError(f"decoder context: k_of({theta}) failed: {exn!r}") from exn
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 0 <= k <= MAX_BLOCKS:
        raise DecodeError(f"decoder context: k_of({theta}) = {k!r} is outside [0, {MAX_BLOCKS}]")
    k = int(k)
    expected = (abstraction_bits(k, n_i, n_m) + 7) // 8
    if len(data) != expected:
        raise DecodeError(
            f"abstraction theta={theta} sends {k} values of {n_m} bits: expected {expected} bytes, "
            f"got {len(data)}"
        )
    levels = r.read_array(n_m, k)
    r.finish()
    return Abstraction(theta, tuple(int(q) for q in levels))


def encode_cells(levels: Sequence[int], n_m: int) -> tuple[bytes, int]:
    """The FI Cells message: the Abstraction of the full-resolution codebook (``n_i = 0``)."""
    return encode_abstraction(Abstraction(0, tuple(levels)), 0, n_m, 1)


def decode_cells(data: bytes, n_m: int, k: int) -> tuple[int, ...]:
    """The levels of a Cells message that sends ``k`` cells (``decode_abstraction``, ``n_i = 0``)."""
    return decode_abstraction(data, 0, n_m, 1, lambda _theta: k).levels


# ---- Path ----------------------------------------------------------------------------------


def _check_shape(shape: Any, error: type[ProtocolError]) -> tuple[int, int]:
    try:
        rows, cols = (_int(n, "map side") for n in shape)
    except (EncodeError, TypeError, ValueError):
        rows = cols = 0
    if not (1 <= rows <= MAX_MAP_SIDE and 1 <= cols <= MAX_MAP_SIDE):
        raise error(f"map shape must be (rows, columns) in [1, {MAX_MAP_SIDE}], got {shape!r:.80}")
    return (rows, cols)


def _first_exit(start: Cell, moves: Sequence[int] | np.ndarray, shape: Cell) -> int | None:
    """Index of the first move that leaves the map, or None when the whole path stays inside."""
    if len(moves) == 0:
        return None
    # int32 is exact: |coordinate| <= MAX_MAP_SIDE + MAX_PATH_MOVES < 2**31
    steps = np.asarray(MOVES, dtype=np.int32)[np.asarray(moves, dtype=np.intp)]
    cells = np.cumsum(steps, axis=0, dtype=np.int32) + np.asarray(start, dtype=np.int32)
    out = (cells < 0).any(axis=1) | (cells[:, 0] >= shape[0]) | (cells[:, 1] >= shape[1])
    return int(np.argmax(out)) if out.any() else None


def path_bits(m: Path, shape: tuple[int, int]) -> int:
    """Bits of a Path message before padding."""
    return coord_bits(shape[0]) + coord_bits(shape[1]) + PATH_COUNT_BITS + MOVE_BITS * len(m.moves)


def encode_path(m: Path, shape: tuple[int, int]) -> tuple[bytes, int]:
    """Payload and bits before padding; ``EncodeError`` if the path leaves the map."""
    shape = _check_shape(shape, EncodeError)
    if not (m.start[0] < shape[0] and m.start[1] < shape[1]):
        raise EncodeError(f"path start {m.start} is outside the {shape[0]}x{shape[1]} map")
    j = _first_exit(m.start, m.moves, shape)
    if j is not None:
        raise EncodeError(
            f"path move {j} ({MOVE_NAMES[m.moves[j]]}) leaves the {shape[0]}x{shape[1]} map"
        )
    w = BitWriter()
    w.write(m.start[0], coord_bits(shape[0]))
    w.write(m.start[1], coord_bits(shape[1]))
    w.write(len(m.moves), PATH_COUNT_BITS)
    w.write_array(np.asarray(m.moves, dtype=np.int64), MOVE_BITS)
    return w.to_bytes(), w.bits


def decode_path(data: bytes, shape: tuple[int, int]) -> Path:
    """Decode a Path on a ``shape`` map: exact length, zero padding, every move inside the map.

    Raises ``DecodeError`` and nothing else.
    """
    try:
        return _decode_path(data, shape)
    except DecodeError:
        raise
    except Exception as exn:  # a safety net: whatever the bytes, only DecodeError escapes
        raise DecodeError(f"invalid path: {exn!r}") from exn


def _decode_path(data: bytes, shape: tuple[int, int]) -> Path:
    shape = _check_shape(shape, DecodeError)
    if not isinstance(data, bytes | bytearray | memoryview):
        raise DecodeError(f"a path payload is bytes, got {type(data).__name__}")
    if len(data) > MAX_PATH_BYTES:
        raise DecodeError(f"path of {len(data)} bytes exceeds MAX_PATH_BYTES = {MAX_PATH_BYTES}")
    r = BitReader(data)
    start = (r.read(coord_bits(shape[0])), r.read(coord_bits(shape[1])))
    if start[0] >= shape[0] or start[1] >= shape[1]:
        raise DecodeError(f"path start {start} is outside the {shape[0]}x{shape[1]} map")
    count = r.read(PATH_COUNT_BITS)
    if count > MAX_PATH_MOVES:
        raise DecodeError(f"path of {count} moves exceeds MAX_PATH_MOVES = {MAX_PATH_MOVES}")
    expected = (r.position + MOVE_BITS * count + 7) // 8
    if len(data) != expected:
        raise DecodeError(f"path of {count} moves is {expected} bytes, got {len(data)}")
    moves = r.read_array(MOVE_BITS, count)
    r.finish()
    j = _first_exit(start, moves, shape)
    if j is not None:
        raise DecodeError(
            f"path move {j} ({MOVE_NAMES[int(moves[j])]}) leaves the {shape[0]}x{shape[1]} map"
        )
    return Path(start, tuple(moves.tolist()))
