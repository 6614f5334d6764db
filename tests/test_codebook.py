from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.codebook import codebook_from_dict, codebook_to_dict, full_resolution, load_codebook
from protocol.errors import CodebookError


def _doc(blocks_per_template: list[list[list[list[int]]]], window: int = 3) -> dict:
    return {
        "format": "commap-codebook/1",
        "window": window,
        "templates": [{"name": f"t{i}", "blocks": b} for i, b in enumerate(blocks_per_template)],
    }


def test_default_codebook_has_ten_templates_over_7x7() -> None:
    cb = load_codebook()
    assert cb.window == 7
    assert len(cb) == 10
    assert cb.index_bits == 4
    sizes = sorted(len(t.blocks) for t in cb.templates)
    assert sizes[0] == 1 and sizes[-1] == 49  # from one value to full resolution
    # some templates leave cells out (the paper's grey cells)
    assert any(sum(len(b) for b in t.blocks) < 49 for t in cb.templates)


def test_index_bits_follow_codebook_size() -> None:
    assert full_resolution(7).index_bits == 0
    cells = [[[0, 0]], [[0, 1]]]
    assert codebook_from_dict(_doc([cells, cells, cells])).index_bits == 2


@pytest.mark.parametrize(
    "doc, message",
    [
        (_doc([[[[0, 0], [0, 1]], [[0, 1]]]]), "overlaps"),
        (_doc([[[[0, 0]], [[3, 0]]]]), "leaves the 3x3 window"),
        (_doc([[[[0, 0]]]], window=4), "odd"),
        (_doc([[], []]), "no blocks"),
        ({"format": "nope"}, "not a codebook"),
        ({"format": "commap-codebook/1", "window": 3}, "malformed"),
    ],
)
def test_invalid_codebooks_are_rejected(doc: dict, message: str) -> None:
    with pytest.raises(CodebookError, match=message):
        codebook_from_dict(doc)


def test_the_nothing_template_sends_no_value() -> None:
    from protocol.codebook import with_nothing

    cb = with_nothing(load_codebook())
    assert len(cb) == 11 and cb.index_bits == 4 and with_nothing(cb) is cb
    assert cb.templates[-1].name == "nothing" and cb.templates[-1].blocks == ()
    known = np.zeros(12 * 12, dtype=bool)
    assert cb.sent_blocks(10, (5, 5), (12, 12), known) == []
    assert codebook_from_dict(codebook_to_dict(cb)) == cb


def test_duplicate_names_rejected() -> None:
    doc = _doc([[[[0, 0]]], [[[0, 0]]]])
    doc["templates"][1]["name"] = "t0"
    with pytest.raises(CodebookError, match="unique"):
        codebook_from_dict(doc)


def test_missing_file_names_path(tmp_path: Path) -> None:
    with pytest.raises(CodebookError, match="nothere.json"):
        load_codebook(tmp_path / "nothere.json")


def test_codebook_file_round_trip(tmp_path: Path) -> None:
    p = tmp_path / "cb.json"
    p.write_text(json.dumps(_doc([[[[0, 0], [1, 1]], [[2, 2]]]])))
    cb = load_codebook(p)
    assert len(cb) == 1 and len(cb.templates[0].blocks) == 2


def test_blocks_at_map_border_drop_outside_cells() -> None:
    cb = load_codebook()
    full = [i for i, t in enumerate(cb.templates) if t.name == "full"][0]
    blocks = cb.blocks_at(full, (0, 0), (10, 10))  # window centred on the corner
    inside = [b for b in blocks if b.size]
    assert len(inside) == 16  # the 4x4 quarter of the 7x7 window that is on the map
    assert sorted(int(b[0]) for b in inside) == sorted(
        r * 10 + c for r in range(4) for c in range(4)
    )


def test_sent_blocks_skip_known_blocks() -> None:
    cb = load_codebook()
    mean = [i for i, t in enumerate(cb.templates) if t.name == "mean"][0]
    known = np.zeros(100, dtype=bool)
    assert len(cb.sent_blocks(mean, (5, 5), (10, 10), known)) == 1
    window = cb.blocks_at(mean, (5, 5), (10, 10))[0]
    known[window] = True
    assert cb.sent_blocks(mean, (5, 5), (10, 10), known) == []
    known[window[0]] = False
    assert len(cb.sent_blocks(mean, (5, 5), (10, 10), known)) == 1


@pytest.mark.parametrize("shape", [(12, 12), (7, 7), (9, 20)])
def test_blocks_at_equals_the_definition_at_every_center(shape: tuple[int, int]) -> None:
    """Inside, on and beyond the border (the fast interior path and the clipped one)."""
    cb = load_codebook()
    rows, cols = shape
    half = cb.window // 2
    for theta, t in enumerate(cb.templates):
        for r in range(-2, rows + 2):
            for c in range(-2, cols + 2):
                got = cb.blocks_at(theta, (r, c), shape)
                assert len(got) == len(t.blocks)
                for b, cells in zip(t.blocks, got, strict=True):
                    want = [
                        (r - half + i) * cols + (c - half + j)
                        for i, j in b.tolist()
                        if 0 <= r - half + i < rows and 0 <= c - half + j < cols
                    ]
                    assert cells.dtype == np.int64 and cells.tolist() == want


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    shape=st.tuples(st.integers(1, 20), st.integers(1, 20)),
    center=st.tuples(st.integers(-3, 22), st.integers(-3, 22)),
    p_known=st.sampled_from([0.0, 0.5, 0.9, 1.0]),
)
def test_sent_blocks_are_the_blocks_with_an_unknown_in_map_cell(
    seed: int, shape: tuple[int, int], center: tuple[int, int], p_known: float
) -> None:
    """The window-at-once path (whole window in the map) and the border path give the
    definition: every block of θ, in template order, with an in-map cell not yet known."""
    cb = load_codebook()
    known = np.random.default_rng(seed).random(shape[0] * shape[1]) < p_known
    for theta in range(len(cb)):
        want = [b for b in cb.blocks_at(theta, center, shape) if b.size and not known[b].all()]
        got = cb.sent_blocks(theta, center, shape, known)
        assert len(got) == len(want)
        assert all(
            np.array_equal(g, w) and g.dtype == w.dtype for g, w in zip(got, want, strict=True)
        )


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), center=st.tuples(st.integers(0, 40), st.integers(0, 40)))
def test_block_means_have_the_bits_of_each_block_s_own_mean(
    seed: int, center: tuple[int, int]
) -> None:
    """One gather and one mean(axis=1) per block size give, bit for bit, each block's
    values[block].mean() (what the encoder quantizes), and None once the window leaves the map."""
    cb = load_codebook()
    shape = (41, 41)
    values = np.random.default_rng(seed).random(shape[0] * shape[1])
    for theta in range(len(cb)):
        got = cb.block_means(theta, center, shape, values)
        blocks = cb.blocks_at(theta, center, shape)
        inside = cb.sent_indices(theta, center, shape, np.zeros(values.size, bool)) is not None
        if not inside:
            assert got is None
            continue
        assert got is not None
        want = np.array([values[b].mean() for b in blocks])
        assert got.tobytes() == want.tobytes()
        every = cb.blocks_of(theta, center, shape, list(range(len(blocks))))
        assert all(np.array_equal(a, b) for a, b in zip(every, blocks, strict=True))
