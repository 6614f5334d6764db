"""Bit packing: unsigned fields, most significant bit first, zero-padded to a whole byte."""

from __future__ import annotations

from .errors import DecodeError, EncodeError


class BitWriter:
    """Accumulates unsigned fields of given widths; ``bytes()`` pads with zero bits."""

    def __init__(self) -> None:
        self._acc = 0
        self._n = 0

    def write(self, value: int, width: int) -> None:
        if width < 0 or not 0 <= value < (1 << width):
            raise EncodeError(f"value {value} does not fit in {width} bits")
        self._acc = (self._acc << width) | value
        self._n += width

    @property
    def bits(self) -> int:
        """Bits written so far (before padding)."""
        return self._n

    def to_bytes(self) -> bytes:
        pad = -self._n % 8
        return (self._acc << pad).to_bytes((self._n + pad) // 8, "big")


class BitReader:
    """Reads unsigned fields MSB-first from ``data``; every read is bounds-checked."""

    def __init__(self, data: bytes) -> None:
        self._data = data
        self._total = len(data) * 8
        self._acc = int.from_bytes(data, "big")
        self._pos = 0

    @property
    def remaining(self) -> int:
        return self._total - self._pos

    def read(self, width: int) -> int:
        if width > self.remaining:
            raise DecodeError(
                f"payload too short: need {width} more bits at bit {self._pos}, "
                f"only {self.remaining} left in {len(self._data)} bytes"
            )
        self._pos += width
        return (self._acc >> (self._total - self._pos)) & ((1 << width) - 1)

    def finish(self) -> None:
        """Check the rest is zero padding shorter than a byte."""
        rest = self.remaining
        if rest >= 8:
            raise DecodeError(f"payload too long: {rest} bits left after the last field")
        if self.read(rest) != 0:
            raise DecodeError("non-zero padding bits after the last field")
