from __future__ import annotations

import numpy as np
import pytest

from supporter.weights import path_weights


@pytest.mark.parametrize("seed", range(10))
def test_weights_match_the_formula(seed: int) -> None:
    rng = np.random.default_rng(seed)
    shape = (9, 12)
    path = [(int(rng.integers(9)), int(rng.integers(12))) for _ in range(int(rng.integers(1, 8)))]
    sigma = float(rng.uniform(0.5, 5))
    w = path_weights(path, shape, sigma)
    for r in range(shape[0]):
        for c in range(shape[1]):
            expected = max(
                np.exp(-((r - pr) ** 2 + (c - pc) ** 2) / (2 * sigma**2)) for pr, pc in path
            )
            assert w[r, c] == pytest.approx(expected, rel=1e-12)


def test_weights_are_one_on_the_path() -> None:
    w = path_weights([(1, 1), (1, 2)], (4, 4), 1.0)
    assert w[1, 1] == w[1, 2] == 1.0
    assert w[3, 3] < w[2, 2] < 1.0


@pytest.mark.parametrize("seed", range(20))
def test_weights_at_some_cells_are_the_transform_s_to_the_bit(seed: int) -> None:
    from supporter.weights import path_weights_at

    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(5, 60)), int(rng.integers(5, 60)))
    path = [
        (int(rng.integers(shape[0])), int(rng.integers(shape[1])))
        for _ in range(int(rng.integers(1, 30)))
    ]
    sigma = float(rng.uniform(0.5, 12))
    # few cells (the k-d tree) and many (the whole-map transform)
    cells = rng.choice(shape[0] * shape[1], size=int(rng.integers(1, 200)), replace=True)
    if seed % 2:
        cells = cells[: max(1, shape[0] * shape[1] // 40)]
    full = path_weights(path, shape, sigma).ravel()
    assert np.array_equal(path_weights_at(path, cells, shape, sigma), full[cells])
    assert path_weights_at([], cells, shape, sigma).tolist() == [0.0] * cells.size
