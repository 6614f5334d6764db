"""Robot-to-robot messages, bit-packed (the bandwidth the paper accounts for).

Every payload is MSB-first and zero-padded to a whole byte (see ``docs/protocol.md``).

Abstraction (Supporter → Seeker, AS strategy)::

    field     width        meaning
    theta     n_i          template index in the codebook, < |Θ|
    level[j]  n_m each     quantized mean of the j-th *sent* block, in template block order
    padding   0..7         zero bits

    n_θ = k_θ·n_m + n_i bits; payload = ceil(n_θ / 8) bytes. k_θ is not sent: both sides derive
    it from the codebook, the window position and what the Seeker knows.

Cells (Supporter → Seeker, FI strategy) is the Abstraction of the one-template, full-resolution
codebook: ``n_i = 0``, so it is just ``level[j]`` (n_m bits each) of the window's cells the Seeker
does not know yet, in the template's block order, which is row-major (increasing map index).

Path (Seeker → Supporter)::

    row, col  ceil(log2 rows), ceil(log2 cols)   start cell (the Seeker's position)
    count     16                                 number of moves, <= MAX_PATH_MOVES
    move[j]   2 each                             0 UP, 1 DOWN, 2 LEFT, 3 RIGHT
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from .bits import BitReader, BitWriter
from .errors import DecodeError, EncodeError

MAX_PATH_MOVES = (1 << 16) - 1
PATH_COUNT_BITS = 16
MOVE_BITS = 2
MAX_BLOCKS = 4096


def coord_bits(n: int) -> int:
    """Bits for a coordinate in ``[0, n)``."""
    return max(1, (n - 1).bit_length())


@dataclass(frozen=True, slots=True)
class Abstraction:
    theta: int
    levels: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class Path:
    start: tuple[int, int]
    moves: tuple[int, ...]

    def __post_init__(self) -> None:
        if len(self.moves) > MAX_PATH_MOVES:
            raise EncodeError(
                f"path of {len(self.moves)} moves exceeds MAX_PATH_MOVES = {MAX_PATH_MOVES}"
            )
        if any(not 0 <= m <= 3 for m in self.moves):
            raise EncodeError(f"path moves must be 0..3, got {self.moves}")


def encode_abstraction(m: Abstraction, n_i: int, n_m: int) -> tuple[bytes, int]:
    """Payload and ``n_θ`` (bits before padding)."""
    w = BitWriter()
    w.write(m.theta, n_i)
    for q in m.levels:
        w.write(q, n_m)
    return w.to_bytes(), w.bits


def decode_abstraction(
    data: bytes, n_i: int, n_m: int, n_templates: int, k_of: Callable[[int], int]
) -> Abstraction:
    """Decode an Abstraction; ``k_of(theta)`` says how many blocks that template sends now."""
    r = BitReader(data)
    theta = r.read(n_i)
    if theta >= n_templates:
        raise DecodeError(f"theta = {theta} is outside the codebook of {n_templates} templates")
    k = k_of(theta)
    expected = (n_i + k * n_m + 7) // 8
    if len(data) != expected:
        raise DecodeError(
            f"abstraction theta={theta} sends {k} values: expected {expected} bytes, got {len(data)}"
        )
    levels = tuple(r.read(n_m) for _ in range(k))
    r.finish()
    return Abstraction(theta, levels)


def encode_path(m: Path, shape: tuple[int, int]) -> tuple[bytes, int]:
    w = BitWriter()
    w.write(m.start[0], coord_bits(shape[0]))
    w.write(m.start[1], coord_bits(shape[1]))
    w.write(len(m.moves), PATH_COUNT_BITS)
    for mv in m.moves:
        w.write(mv, MOVE_BITS)
    return w.to_bytes(), w.bits


def path_bits(m: Path, shape: tuple[int, int]) -> int:
    """Bits of a Path message before padding."""
    return coord_bits(shape[0]) + coord_bits(shape[1]) + PATH_COUNT_BITS + MOVE_BITS * len(m.moves)


def decode_path(data: bytes, shape: tuple[int, int]) -> Path:
    r = BitReader(data)
    start = (r.read(coord_bits(shape[0])), r.read(coord_bits(shape[1])))
    if start[0] >= shape[0] or start[1] >= shape[1]:
        raise DecodeError(f"path start {start} is outside the {shape[0]}x{shape[1]} map")
    count = r.read(PATH_COUNT_BITS)
    if count * MOVE_BITS > r.remaining:
        raise DecodeError(f"path says {count} moves but only {r.remaining} bits follow")
    moves = tuple(r.read(MOVE_BITS) for _ in range(count))
    r.finish()
    return Path(start, moves)
