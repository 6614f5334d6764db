"""ROS map_server maps read as map_server reads them (world.rosmap): YAML styles, PGM P2/P5, PNG,
the three modes, unknown cells, and one-line errors for what map_server refuses too."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.real_maps import FIXTURES, TURTLEBOT, TURTLEBOT_PGM
from world.errors import MapError
from world.maps import MAX_MAP_CELLS, load_map, load_ros_map, read_map
from world.rosmap import read_ros_map

LAB_KNOWN = (slice(6, 16), slice(10, 30))  # the mapped room of tests/data/maps/lab.pgm


def lab_expected() -> np.ndarray:
    """lab.pgm decoded by hand: 0 -> 1.0 (wall), 254 -> 0.0 (free), 205 -> NaN (unknown)."""
    grid = np.full((24, 40), np.nan)
    grid[6:16, 10:30] = 1.0
    grid[7:15, 11:29] = 0.0
    grid[10, 29] = 0.0
    return grid


def write(folder: Path, yaml_text: str, image: bytes, name: str = "m.pgm") -> Path:
    (folder / name).write_bytes(image)
    path = folder / "m.yaml"
    path.write_text(yaml_text.replace("IMAGE", name))
    return path


def pgm(values: list[list[int]]) -> bytes:
    rows, cols = len(values), len(values[0])
    body = "\n".join(" ".join(str(v) for v in row) for row in values)
    return f"P2\n{cols} {rows}\n255\n{body}\n".encode()


# --------------------------------------------------------------------------- fixture files


@pytest.mark.parametrize("name", ["lab.yaml", "lab_p5.yaml"])
def test_lab_p2_and_p5_with_comments_trailing_bytes_and_extra_key(name: str) -> None:
    # lab.pgm: P2 with header and body comments and trailing blank lines; lab_p5.pgm: P5 with
    # one trailing newline; lab.yaml has an extra key (ignored, as map_server ignores it)
    np.testing.assert_array_equal(read_ros_map(FIXTURES / name), lab_expected())


def test_block_style_origin_png_scale_mode_unknown_is_transparent() -> None:
    grid = read_ros_map(FIXTURES / "lab_scale.yaml")
    expected = lab_expected()
    # the 50% grey patch: occ = 127/255, ramp (occ - 0.196) / (0.65 - 0.196)
    expected[8:10, 12:14] = (127 / 255 - 0.196) / (0.65 - 0.196)
    np.testing.assert_allclose(grid, expected, atol=1e-12)
    assert np.isnan(grid).sum() == 24 * 40 - 10 * 20


@pytest.mark.parametrize(("unknown", "value"), [("prior", 0.5), ("free", 0.0), ("occupied", 1.0)])
def test_unknown_policy(unknown: str, value: float) -> None:
    grid = load_ros_map(FIXTURES / "lab.yaml", unknown)
    assert not np.isnan(grid).any()
    assert (grid[0, :] == value).all() and grid[LAB_KNOWN][1, 1] == 0.0
    np.testing.assert_array_equal(load_map(FIXTURES / "lab.yaml", unknown), grid)
    if unknown == "prior":
        np.testing.assert_array_equal(load_map(FIXTURES / "lab.yaml"), grid)  # the default


def test_turtlebot_matches_independent_decoding() -> None:
    raw = TURTLEBOT_PGM.read_bytes()
    pixels = np.frombuffer(raw[-384 * 384 :], dtype=np.uint8).reshape(384, 384)
    # 205: occ = 50/255 = 0.19608 is not < free_thresh 0.196, so unknown (map_server's -1)
    expected = np.select([pixels == 0, pixels == 254, pixels == 205], [1.0, 0.0, np.nan], -1.0)
    np.testing.assert_array_equal(read_map(TURTLEBOT), expected)
    assert np.isnan(expected).sum() > 100_000
    np.testing.assert_array_equal(load_map(TURTLEBOT), np.nan_to_num(expected, nan=0.5))


# --------------------------------------------------------------------------- modes


def test_trinary_thresholds_are_strict_and_negate(tmp_path: Path) -> None:
    # occ = 1 - v / 255 (nav2); thresholds set to exact pixel levels: occ == thresh is unknown
    values = [[0, 89, 90, 204, 205, 255]]
    occ = [1.0 - v / 255 for v in values[0]]
    text = f"image: IMAGE\noccupied_thresh: {occ[2]!r}\nfree_thresh: {occ[4]!r}\n"
    grid = read_ros_map(write(tmp_path, text, pgm(values)))
    np.testing.assert_array_equal(grid, [[1.0, 1.0, np.nan, np.nan, np.nan, 0.0]])
    negated = read_ros_map(write(tmp_path, text + "negate: 1\n", pgm(values)))
    # negate: occ = v / 255 -> 0 free; 255 occupied
    assert negated[0, 0] == 0.0 and negated[0, 5] == 1.0


def test_raw_mode_percent_and_unknown(tmp_path: Path) -> None:
    grid = read_ros_map(write(tmp_path, "image: IMAGE\nmode: raw\n", pgm([[0, 37, 100, 101, 255]])))
    np.testing.assert_array_equal(grid, [[0.0, 0.37, 1.0, np.nan, np.nan]])


def test_scale_mode_on_a_pgm_has_no_unknown(tmp_path: Path) -> None:
    # map_server's scale mode calls only transparent pixels unknown: 205 is a faint ramp value
    grid = read_ros_map(write(tmp_path, "image: IMAGE\nmode: scale\n", pgm([[0, 205, 254]])))
    assert grid[0, 0] == 1.0 and grid[0, 2] == 0.0
    assert 0.0 < grid[0, 1] < 0.001


def test_rgb_png_and_bmp_average_channels(tmp_path: Path) -> None:
    rgb = np.zeros((1, 3, 3), dtype=np.uint8)
    rgb[0, 1] = (255, 255, 0)  # mean 170: occ 0.333 unknown
    rgb[0, 2] = 255
    for suffix in ("png", "bmp"):
        Image.fromarray(rgb, "RGB").save(tmp_path / f"m.{suffix}")
        (tmp_path / "m.yaml").write_text(f"image: m.{suffix}\n")
        np.testing.assert_array_equal(read_ros_map(tmp_path / "m.yaml"), [[1.0, np.nan, 0.0]])


def test_16_bit_pgm(tmp_path: Path) -> None:
    values = np.array([[0, 65535, 30000]], dtype=">u2")
    image = b"P5\n3 1\n65535\n" + values.tobytes()
    np.testing.assert_array_equal(
        read_ros_map(write(tmp_path, "image: IMAGE\n", image)), [[1.0, 0.0, np.nan]]
    )


# --------------------------------------------------------------------------- refused


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("resolution: 0.05\n", "'image' is missing"),
        ("image: IMAGE\noccupied_thresh: 1.5\n", "occupied_thresh.*1.5"),
        ("image: IMAGE\nfree_thresh: 0.7\n", "free_thresh.*0.7.*occupied_thresh.*0.65"),
        ("image: IMAGE\noccupied_thresh: abc\n", "occupied_thresh.*abc"),
        ("image: IMAGE\noccupied_thresh: .nan\n", "occupied_thresh.*nan"),
        ("image: IMAGE\nmode: fancy\n", "fancy"),
        ("image: IMAGE\nnegate: 2\n", "negate.*2"),
        ("image: IMAGE\nresolution: -0.05\n", "resolution"),
        ("image: IMAGE\norigin: [1.0, 2.0]\n", "origin"),
        ("image: IMAGE\norigin: [1.0, 2.0, x]\n", "origin"),
        ("image: IMAGE\n  nested: [\n", "not valid YAML at line"),
        ("- image\n", "mapping"),
    ],
)
def test_bad_yaml_one_line_error(tmp_path: Path, text: str, needle: str) -> None:
    with pytest.raises(MapError, match=needle) as info:
        read_ros_map(write(tmp_path, text, pgm([[0]])))
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("image", "needle"),
    [
        (b"P5\n3 2\n255\n\x00\x00", "truncated"),
        (b"P2\n3 2\n255\n0 3 4\n7 8\n", "truncated"),
        (b"P2\n3 2\n255\n0 3 4\n7 x 10\n", "cannot decode"),
        (b"GIF-ish", "not an image"),
        (b"P5\n5000 5000\n255\n\x00", f"MAX_MAP_CELLS = {MAX_MAP_CELLS}"),
    ],
)
def test_bad_image_one_line_error(tmp_path: Path, image: bytes, needle: str) -> None:
    with pytest.raises(MapError, match=needle) as info:
        read_ros_map(write(tmp_path, "image: IMAGE\n", image))
    assert "\n" not in str(info.value)


def test_huge_png_header_refused_before_decoding(tmp_path: Path) -> None:
    # a 1-bit 8000x8000 PNG is a few kB on disk; its header announces 64M pixels
    Image.new("1", (8000, 8000)).save(tmp_path / "big.png")
    (tmp_path / "m.yaml").write_text("image: big.png\n")
    with pytest.raises(MapError, match="8000x8000.*MAX_MAP_CELLS"):
        read_ros_map(tmp_path / "m.yaml")


def test_missing_files(tmp_path: Path) -> None:
    with pytest.raises(MapError, match="nope.yaml"):
        read_ros_map(tmp_path / "nope.yaml")
    (tmp_path / "m.yaml").write_text("image: ghost.pgm\n")
    with pytest.raises(MapError, match="ghost.pgm"):
        read_ros_map(tmp_path / "m.yaml")
