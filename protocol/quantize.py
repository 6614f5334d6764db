"""Uniform quantization of occupancy values to ``n_m`` bits (DESIGN.md §4).

A value ``v`` in [0, 1] is sent as the integer ``q = round(v * (2**n_m - 1))``; the receiver reads
``q / (2**n_m - 1)``. The true value then lies within half a quantization step of the level, which
is why the decoder uses interval constraints ``|A x - o| <= half_step`` instead of equalities.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .errors import EncodeError

MIN_VALUE_BITS = 1
MAX_VALUE_BITS = 32


def check_value_bits(n_m: int) -> None:
    """Raise ``EncodeError`` unless ``n_m`` is a supported value width."""
    if not MIN_VALUE_BITS <= n_m <= MAX_VALUE_BITS:
        raise EncodeError(
            f"n_m = {n_m} bits per value is outside [{MIN_VALUE_BITS}, {MAX_VALUE_BITS}]"
        )


def levels(n_m: int) -> int:
    """Largest level of an ``n_m``-bit value: ``2**n_m - 1``."""
    check_value_bits(n_m)
    return (1 << n_m) - 1


def half_step(n_m: int) -> float:
    """Half a quantization step: the largest error of a quantized value."""
    return 0.5 / levels(n_m)


def quantize(values: npt.ArrayLike, n_m: int) -> npt.NDArray[np.int64]:
    """Quantize values in [0, 1] to integer levels in ``[0, 2**n_m - 1]`` (round half to even)."""
    v = np.asarray(values, dtype=np.float64)
    if v.size and (not np.all(np.isfinite(v)) or v.min() < 0.0 or v.max() > 1.0):
        raise EncodeError(f"values to quantize must be finite and in [0, 1], got {v!r}")
    return np.rint(v * levels(n_m)).astype(np.int64)


def dequantize(q: npt.ArrayLike, n_m: int) -> npt.NDArray[np.float64]:
    """The value a level stands for: ``q / (2**n_m - 1)``."""
    return np.asarray(q, dtype=np.float64) / levels(n_m)
