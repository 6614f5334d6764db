from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol.errors import EncodeError
from protocol.quantize import dequantize, half_step, levels, quantize


@given(st.floats(0.0, 1.0), st.integers(1, 16))
def test_error_within_half_step(v: float, n_m: int) -> None:
    q = quantize([v], n_m)
    assert 0 <= q[0] <= levels(n_m)
    assert abs(dequantize(q, n_m)[0] - v) <= half_step(n_m) + 1e-15


def test_endpoints_and_width() -> None:
    assert quantize([0.0, 1.0], 12).tolist() == [0, 4095]
    assert half_step(12) == pytest.approx(0.5 / 4095)
    assert quantize([0.5], 1).tolist() == [0]  # round half to even


@pytest.mark.parametrize("bad", [[-0.1], [1.5], [float("nan")]])
def test_out_of_range_rejected(bad: list[float]) -> None:
    with pytest.raises(EncodeError):
        quantize(np.array(bad), 12)


def test_bad_width_rejected() -> None:
    with pytest.raises(EncodeError, match="n_m"):
        levels(0)
