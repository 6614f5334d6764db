"""Tests for world.maps: Moving AI files, .npy, resample (mean) and the maze generator."""

from __future__ import annotations

import sys
from collections import deque
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

# The package is not installed in the venv and pytest puts only tests/ on sys.path; make the
# repository root importable (harmless once pyproject sets `pythonpath = ["."]`).
_ROOT = str(Path(__file__).resolve().parents[1])
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)

from tests.real_maps import ARENA, DEN312D, MOVINGAI  # noqa: E402
from world.errors import MapError  # noqa: E402
from world.maps import load_map, load_movingai, maze, resample  # noqa: E402

Grid = npt.NDArray[np.float64]


# --------------------------------------------------------------------------- helpers


def free_graph(grid: Grid) -> tuple[int, int]:
    """(number of free cells, number of 4-adjacent free-cell pairs)."""
    free = grid == 0.0
    edges = int((free[1:, :] & free[:-1, :]).sum() + (free[:, 1:] & free[:, :-1]).sum())
    return int(free.sum()), edges


def connected(grid: Grid) -> bool:
    """True if all free cells are 4-connected (BFS from one free cell)."""
    free = np.argwhere(grid == 0.0)
    if len(free) == 0:
        return True
    seen = {tuple(free[0])}
    queue = deque(seen)
    while queue:
        r, c = queue.popleft()
        for nr, nc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            if (
                0 <= nr < grid.shape[0]
                and 0 <= nc < grid.shape[1]
                and grid[nr, nc] == 0.0
                and (nr, nc) not in seen
            ):
                seen.add((nr, nc))
                queue.append((nr, nc))
    return len(seen) == len(free)


# --------------------------------------------------------------------------- real files


@pytest.mark.parametrize("path", MOVINGAI, ids=lambda p: p.name)
def test_movingai_real_files(path: Path) -> None:
    lines = path.read_text().splitlines()
    height, width = int(lines[1].split()[1]), int(lines[2].split()[1])
    grid = load_movingai(path)
    assert grid.shape == (height, width)
    rows = lines[4 : 4 + height]
    expected = np.array([[1.0 if ch in "@OTW" else 0.0 for ch in row] for row in rows])
    np.testing.assert_array_equal(grid, expected)
    np.testing.assert_array_equal(load_map(path), expected)


def test_movingai_known_cells() -> None:
    arena = load_movingai(ARENA)
    assert arena.shape == (49, 49)
    assert arena[0, 0] == 1.0  # 'T'
    assert arena[1, 3] == 0.0  # 'TTT.' -> '.'
    den = load_movingai(DEN312D)
    assert den.shape == (81, 65)
    assert den[24, 13] == 1.0  # '@'
    assert den[24, 3] == 0.0  # '.'


# --------------------------------------------------------------------------- Moving AI


def write_movingai(
    path: Path, rows: list[str], height: int | None = None, width: int | None = None
) -> Path:
    """Write a Moving AI map of ``rows``; ``height``/``width`` override the header values."""
    h = len(rows) if height is None else height
    w = len(rows[0]) if width is None else width
    path.write_text(f"type octile\nheight {h}\nwidth {w}\nmap\n" + "\n".join(rows) + "\n")
    return path


def test_movingai_chars(tmp_path: Path) -> None:
    path = write_movingai(tmp_path / "t.map", ["@.GS", "OTW.", "...."])
    expected = [[1.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0]]
    grid = load_movingai(path)
    assert grid.dtype == np.float64
    np.testing.assert_array_equal(grid, expected)


def test_movingai_crlf_and_trailing_blank(tmp_path: Path) -> None:
    path = tmp_path / "crlf.map"
    path.write_bytes(b"type octile\r\nheight 2\r\nwidth 3\r\nmap\r\n.@.\r\n@..\r\n\r\n")
    np.testing.assert_array_equal(load_movingai(path), [[0, 1, 0], [1, 0, 0]])


def test_movingai_bad_char(tmp_path: Path) -> None:
    path = write_movingai(tmp_path / "bad.map", ["....", "..x.", "...."])
    with pytest.raises(MapError, match=r"line 6, column 3.*'x'"):
        load_movingai(path)


def test_movingai_wrong_row_count(tmp_path: Path) -> None:
    path = write_movingai(tmp_path / "rows.map", ["....", "...."], height=3)
    with pytest.raises(MapError, match="height 3.*2 rows"):
        load_movingai(path)


def test_movingai_extra_rows(tmp_path: Path) -> None:
    path = write_movingai(tmp_path / "more.map", ["....", "....", "...."], height=2)
    with pytest.raises(MapError, match="height 2.*3 rows"):
        load_movingai(path)


def test_movingai_wrong_width(tmp_path: Path) -> None:
    path = write_movingai(tmp_path / "w.map", ["....", "...", "...."])
    with pytest.raises(MapError, match="line 6.*3 characters.*width 4"):
        load_movingai(path)


@pytest.mark.parametrize(
    "text",
    [
        "height 2\nwidth 2\nmap\n..\n..\n",
        "type octile\nheight two\nwidth 2\nmap\n..\n..\n",
        "type octile\nwidth 2\nheight 2\nmap\n..\n..\n",
        "type octile\nheight 2\nwidth 2\n..\n..\n",
        "type octile\nheight 2\n",
    ],
)
def test_movingai_bad_header(tmp_path: Path, text: str) -> None:
    path = tmp_path / "h.map"
    path.write_text(text)
    with pytest.raises(MapError, match="expected"):
        load_movingai(path)


def test_movingai_too_large(tmp_path: Path) -> None:
    path = tmp_path / "big.map"
    path.write_text("type octile\nheight 5000\nwidth 5000\nmap\n")
    with pytest.raises(MapError, match="MAX_MAP_CELLS"):
        load_movingai(path)


# --------------------------------------------------------------------------- load_map / npy


def test_load_map_npy(tmp_path: Path) -> None:
    arr = np.array([[0, 1], [1, 0], [0, 0]], dtype=np.uint8)
    np.save(tmp_path / "g.npy", arr)
    grid = load_map(tmp_path / "g.npy")
    assert grid.dtype == np.float64
    np.testing.assert_array_equal(grid, arr)
    np.save(tmp_path / "f.npy", np.full((2, 2), 0.25))
    np.testing.assert_array_equal(load_map(tmp_path / "f.npy"), np.full((2, 2), 0.25))


@pytest.mark.parametrize(
    ("arr", "needle"),
    [
        (np.zeros((2, 2, 2)), "2-D"),
        (np.zeros(4), "2-D"),
        (np.array([[0.0, 1.5]]), r"\[0, 1\]"),
        (np.array([[0.0, np.inf]]), "finite"),
        (np.array([["a", "b"]]), "dtype"),
    ],
)
def test_load_map_bad_npy(tmp_path: Path, arr: np.ndarray, needle: str) -> None:
    np.save(tmp_path / "bad.npy", arr)
    with pytest.raises(MapError, match=needle):
        load_map(tmp_path / "bad.npy")


def test_load_map_not_npy(tmp_path: Path) -> None:
    (tmp_path / "junk.npy").write_bytes(b"not numpy")
    with pytest.raises(MapError, match="junk.npy"):
        load_map(tmp_path / "junk.npy")
    with pytest.raises(MapError, match="missing.npy"):
        load_map(tmp_path / "missing.npy")


def test_load_map_unknown_suffix(tmp_path: Path) -> None:
    with pytest.raises(MapError, match=r"'\.png'.*\.yaml.*\.map.*\.npy"):
        load_map(tmp_path / "map.png")


# --------------------------------------------------------------------------- resample


def test_resample_integer_ratio_block_means() -> None:
    grid = np.arange(24, dtype=np.float64).reshape(4, 6) / 23
    out = resample(grid, (2, 3))
    expected = np.array(
        [[grid[r : r + 2, c : c + 2].mean() for c in range(0, 6, 2)] for r in range(0, 4, 2)]
    )
    np.testing.assert_allclose(out, expected, atol=1e-14)
    # By hand for the first block: (0 + 1 + 6 + 7) / 4 / 23
    assert out[0, 0] == pytest.approx(14 / 4 / 23, abs=1e-14)


def test_resample_fractional_overlap() -> None:
    # 3 -> 2: each output covers 1.5 inputs: (a + b/2) / 1.5 and (b/2 + c) / 1.5
    a, b, c = 0.0, 0.6, 0.9
    out = resample(np.array([[a, b, c]]), (1, 2))
    np.testing.assert_allclose(out, [[(a + b / 2) / 1.5, (b / 2 + c) / 1.5]], atol=1e-14)
    # 5 -> 2 along rows: each output covers 2.5 inputs
    col = np.array([[1.0], [0.0], [1.0], [0.0], [0.0]])
    np.testing.assert_allclose(resample(col, (2, 1)), [[1.5 / 2.5], [0.5 / 2.5]], atol=1e-14)


def test_resample_int_size_keeps_aspect() -> None:
    assert resample(np.zeros((100, 50)), 10).shape == (10, 5)
    assert resample(np.zeros((50, 100)), 10).shape == (5, 10)
    assert resample(np.zeros((7, 3)), 5).shape == (5, 2)  # 3 * 5 / 7 = 2.14 -> 2
    assert resample(np.zeros((100, 1)), 10).shape == (10, 1)  # never below 1


def test_resample_identity() -> None:
    grid = np.random.default_rng(0).random((5, 7))
    np.testing.assert_allclose(resample(grid, (5, 7)), grid, atol=1e-15)


@pytest.mark.parametrize("size", [0, -3, (0, 2), (2, 0), 8, (5, 2), (2, 5)])
def test_resample_rejects_bad_size(size: int | tuple[int, int]) -> None:
    with pytest.raises(MapError, match="size"):
        resample(np.zeros((4, 4)), size)


def test_resample_rejects_bad_grid() -> None:
    with pytest.raises(MapError, match=r"\[0, 1\]"):
        resample(np.full((4, 4), 2.0), 2)
    with pytest.raises(MapError, match="2-D"):
        resample(np.zeros(4), 2)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    out_r=st.integers(1, 6),
    out_c=st.integers(1, 6),
    k_r=st.integers(1, 5),
    k_c=st.integers(1, 5),
)
def test_resample_integer_ratio_properties(
    seed: int, out_r: int, out_c: int, k_r: int, k_c: int
) -> None:
    rng = np.random.default_rng(seed)
    grid = rng.random((out_r * k_r, out_c * k_c))
    grid[rng.random(grid.shape) < 0.3] = 1.0
    out = resample(grid, (out_r, out_c))
    assert out.shape == (out_r, out_c)
    assert out.min() >= 0.0 and out.max() <= 1.0
    assert abs(out.mean() - grid.mean()) < 1e-12
    blocks = grid.reshape(out_r, k_r, out_c, k_c).mean(axis=(1, 3))
    np.testing.assert_allclose(out, blocks, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    shape=st.tuples(st.integers(1, 40), st.integers(1, 40)),
    frac=st.tuples(st.floats(0.01, 1.0), st.floats(0.01, 1.0)),
    value=st.sampled_from([0.0, 1.0, 0.5, 0.3, 1 / 3]),
)
def test_resample_any_ratio_properties(
    seed: int, shape: tuple[int, int], frac: tuple[float, float], value: float
) -> None:
    size = (max(1, round(shape[0] * frac[0])), max(1, round(shape[1] * frac[1])))
    grid = np.random.default_rng(seed).random(shape)
    out = resample(grid, size)
    assert out.shape == size
    assert out.min() >= 0.0 and out.max() <= 1.0
    # every output cell is a weighted mean: inside the input's range
    assert out.min() >= grid.min() - 1e-12 and out.max() <= grid.max() + 1e-12
    constant = resample(np.full(shape, value), size)
    np.testing.assert_allclose(constant, value, atol=1e-12, rtol=0)


# --------------------------------------------------------------------------- maze


def test_maze_deterministic() -> None:
    np.testing.assert_array_equal(maze(7), maze(7))
    np.testing.assert_array_equal(maze(3, size=21, loops=0.3), maze(3, size=21, loops=0.3))
    assert any(not np.array_equal(maze(0), maze(s)) for s in range(1, 5))


@pytest.mark.parametrize("size", [5, 6, 11, 30, 31])
def test_maze_structure(size: int) -> None:
    grid = maze(1, size=size)
    assert grid.shape == (size, size)
    assert grid.dtype == np.float64
    assert set(np.unique(grid).tolist()) <= {0.0, 1.0}
    assert (grid[0, :] == 1).all() and (grid[-1, :] == 1).all()
    assert (grid[:, 0] == 1).all() and (grid[:, -1] == 1).all()
    if size % 2 == 0:
        assert (grid[-2, :] == 1).all() and (grid[:, -2] == 1).all()
    # one-cell corridors: no 2x2 block is entirely free
    free = grid == 0.0
    assert not (free[1:, 1:] & free[:-1, 1:] & free[1:, :-1] & free[:-1, :-1]).any()
    assert connected(grid)


def test_maze_has_loops_at_default() -> None:
    grid = maze(42, size=30, loops=0.1)
    nodes, edges = free_graph(grid)
    assert edges >= nodes  # a connected graph with >= n edges has a cycle
    assert connected(grid)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), size=st.integers(5, 41))
def test_maze_without_loops_is_a_tree(seed: int, size: int) -> None:
    grid = maze(seed, size=size, loops=0.0)
    nodes, edges = free_graph(grid)
    assert edges == nodes - 1
    assert connected(grid)
    m = (size - 1) // 2
    assert nodes == 2 * m * m - 1  # m*m lattice cells + (m*m - 1) passages


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), size=st.integers(5, 41), loops=st.floats(0.0, 1.0))
def test_maze_connected_any_loops(seed: int, size: int, loops: float) -> None:
    grid = maze(seed, size=size, loops=loops)
    assert connected(grid)
    assert set(np.unique(grid).tolist()) <= {0.0, 1.0}


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [({"size": 4}, "size.*4"), ({"size": 0}, "size"), ({"loops": 1.5}, "loops.*1.5")],
)
def test_maze_rejects_bad_args(kwargs: dict[str, float], needle: str) -> None:
    with pytest.raises(MapError, match=needle):
        maze(0, **kwargs)  # type: ignore[arg-type]
