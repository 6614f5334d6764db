"""Bit packing: unsigned fields, most significant bit first, zero-padded to a whole byte.

Rules of this module (``docs/protocol.md``, "Bit order and padding"):

- a field of width ``w`` holds an unsigned integer in ``[0, 2**w)``; ``w`` is in
  ``[0, MAX_FIELD_BITS]`` (a zero-width field holds 0 and takes no bits);
- fields follow each other with no gaps, the first bit written is the most significant bit of the
  first byte;
- the last byte is completed with zero bits; a reader rejects non-zero padding and any whole
  byte left over after the last field.

Both classes work in time linear in the payload: the writer flushes whole bytes as it goes and the
reader slices only the bytes a field spans, so a maximal payload never costs quadratic big-integer
shifts.
"""

from __future__ import annotations

import operator

import numpy as np
import numpy.typing as npt

from .errors import DecodeError, EncodeError

MAX_FIELD_BITS = 64
_FLUSH_BITS = 64  # the writer keeps fewer than this many pending bits between writes


def _width(width: int, error: type[Exception]) -> int:
    if isinstance(width, bool) or not isinstance(width, int):
        raise error(f"a field width must be an int, got {width!r}")
    if not 0 <= width <= MAX_FIELD_BITS:
        raise error(f"field width {width} is outside [0, {MAX_FIELD_BITS}] bits")
    return width


class BitWriter:
    """Accumulates unsigned fields of given widths; ``to_bytes()`` pads with zero bits."""

    def __init__(self) -> None:
        self._out = bytearray()
        self._acc = 0  # pending bits, fewer than _FLUSH_BITS + MAX_FIELD_BITS
        self._pending = 0
        self._n = 0

    def write(self, value: int, width: int) -> None:
        """Append ``value`` as a ``width``-bit field; ``EncodeError`` if it does not fit."""
        width = _width(width, EncodeError)
        if isinstance(value, bool):
            raise EncodeError(f"a field value must be an integer, got {value!r}")
        try:
            v = operator.index(value)
        except TypeError:
            raise EncodeError(f"a field value must be an integer, got {value!r:.80}") from None
        if not 0 <= v < (1 << width):
            raise EncodeError(
                f"value {v} does not fit in {width} bits: it must be in [0, {(1 << width) - 1}]"
            )
        self._acc = (self._acc << width) | v
        self._pending += width
        self._n += width
        if self._pending >= _FLUSH_BITS:
            whole = self._pending // 8
            keep = self._pending - 8 * whole
            self._out += (self._acc >> keep).to_bytes(whole, "big")
            self._acc &= (1 << keep) - 1
            self._pending = keep

    def write_array(self, values: npt.ArrayLike, width: int) -> None:
        """Append every value of ``values`` as a ``width``-bit field (``width`` < 63), in order;
        the same bits as calling :meth:`write` for each, in time linear in the fields."""
        width = _width(width, EncodeError)
        if width >= 63:
            raise EncodeError(f"write_array handles fields narrower than 63 bits, not {width}")
        v = np.asarray(values)
        if v.ndim != 1 or (v.size and v.dtype.kind not in "iu"):
            raise EncodeError(f"write_array takes a flat sequence of integers, got {v.dtype}")
        if v.size == 0 or width == 0:
            if v.size and v.any():
                raise EncodeError("a 0-bit field holds only 0")
            return
        bad = np.flatnonzero((v < 0) | (v >= (1 << width)))  # on the input dtype: no wrap-around
        if bad.size:
            raise EncodeError(
                f"value {int(v[bad[0]])} (field {int(bad[0])}) does not fit in {width} bits: "
                f"it must be in [0, {(1 << width) - 1}]"
            )
        v = v.astype(np.int64)
        bits = ((v[:, None] >> np.arange(width - 1, -1, -1)) & 1).astype(np.uint8).ravel()
        n = bits.size
        self._acc = (self._acc << n) | (
            int.from_bytes(np.packbits(bits).tobytes(), "big") >> (-n % 8)
        )
        self._pending += n
        self._n += n
        whole = self._pending // 8
        keep = self._pending - 8 * whole
        self._out += (self._acc >> keep).to_bytes(whole, "big")
        self._acc &= (1 << keep) - 1
        self._pending = keep

    @property
    def bits(self) -> int:
        """Bits written so far (before padding)."""
        return self._n

    def to_bytes(self) -> bytes:
        """The fields written so far, zero-padded to a whole byte."""
        pad = -self._pending % 8
        tail = (self._acc << pad).to_bytes((self._pending + pad) // 8, "big")
        return bytes(self._out) + tail


class BitReader:
    """Reads unsigned fields MSB-first from ``data``; every read is bounds-checked.

    Every failure is a :class:`DecodeError`. Callers check ``len(data)`` against their own
    ``MAX_*`` limit before constructing a reader.
    """

    def __init__(self, data: bytes) -> None:
        self._data = bytes(data)
        self._total = len(self._data) * 8
        self._pos = 0

    @property
    def position(self) -> int:
        """Bits read so far."""
        return self._pos

    @property
    def remaining(self) -> int:
        """Bits not read yet (padding included)."""
        return self._total - self._pos

    def _need(self, bits: int) -> None:
        if bits > self.remaining:
            raise DecodeError(
                f"payload too short: need {bits} more bits at bit {self._pos}, "
                f"only {self.remaining} left in {len(self._data)} bytes"
            )

    def read(self, width: int) -> int:
        """The next ``width``-bit field."""
        width = _width(width, DecodeError)
        self._need(width)
        first, end = self._pos // 8, (self._pos + width + 7) // 8
        chunk = int.from_bytes(self._data[first:end], "big")
        self._pos += width
        return (chunk >> (8 * end - self._pos)) & ((1 << width) - 1)

    def read_array(self, width: int, count: int) -> npt.NDArray[np.int64]:
        """The next ``count`` fields of ``width`` bits (``width`` < 63), as an int64 array."""
        width = _width(width, DecodeError)
        if width >= 63:
            raise DecodeError(f"read_array handles fields narrower than 63 bits, not {width}")
        if isinstance(count, bool) or not isinstance(count, int) or count < 0:
            raise DecodeError(f"a field count must be a non-negative int, got {count!r}")
        self._need(width * count)  # before allocating anything
        if width == 0 or count == 0:
            self._pos += width * count
            return np.zeros(count, dtype=np.int64)
        first, end = self._pos // 8, (self._pos + width * count + 7) // 8
        raw = np.frombuffer(self._data, dtype=np.uint8, count=end - first, offset=first)
        skip = self._pos - 8 * first
        bits = np.unpackbits(raw)[skip : skip + width * count].reshape(count, width)
        self._pos += width * count
        out = np.zeros(count, dtype=np.int64)
        for j in range(width):  # one bit column at a time: memory stays ~9 bytes per field
            out <<= 1
            out |= bits[:, j]
        return out

    def finish(self) -> None:
        """Check the rest is zero padding shorter than a byte."""
        rest = self.remaining
        if rest >= 8:
            raise DecodeError(
                f"payload too long: {rest} bits ({rest // 8} whole bytes) left after the last field"
            )
        if self.read(rest) != 0:
            raise DecodeError(
                f"non-zero padding: the last {rest} bits after the last field must be 0"
            )
