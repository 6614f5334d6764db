"""The codebook Θ: the abstraction templates both robots know (paper §II, DESIGN.md §4).

A template partitions (part of) the Supporter's square window into blocks; the abstraction sends
one value per block, the mean of the block's cells. Cells a template leaves out are not described
(the paper's grey cells). Templates are data: the default set lives in
``protocol/data/default_codebook.json`` and a scenario may name another file of the same format::

    {"format": "commap-codebook/1", "window": 7,
     "templates": [{"name": "full", "blocks": [[[0, 0]], [[0, 1]], ...]}, ...]}

Offsets are ``[row, column]`` inside the window, ``(0, 0)`` at its top-left. Rules (checked on
load): the window is odd; every block is non-empty and inside the window; the blocks of a template
are disjoint; names are unique; at most ``MAX_TEMPLATES`` templates. A template may have no
blocks at all (:func:`with_nothing`): choosing it sends no value, ``n_θ = n_i``.

What is sent (DESIGN.md §4): only a block's cells inside the map count, and a block whose in-map
cells the Seeker already knows is not sent, so ``k_θ`` is the number of blocks actually sent.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .errors import CodebookError

CODEBOOK_FORMAT = "commap-codebook/1"
MAX_TEMPLATES = 256
MAX_WINDOW = 31
MAX_CODEBOOK_BYTES = 1 << 20  # a codebook file is read only up to this size (the default: 3 kB)
DEFAULT_CODEBOOK = "default"

IndexArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True, eq=False)
class Template:
    """One abstraction θ: its name and its blocks as arrays of ``(row, col)`` window offsets."""

    name: str
    blocks: tuple[IndexArray, ...]
    description: str = ""

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Template)
            and (self.name, self.description, len(self.blocks))
            == (other.name, other.description, len(other.blocks))
            and all(np.array_equal(a, b) for a, b in zip(self.blocks, other.blocks, strict=True))
        )

    def __hash__(self) -> int:
        return hash((self.name, tuple(b.tobytes() for b in self.blocks)))


@dataclass(frozen=True, slots=True)
class Codebook:
    """The set Θ of templates over a ``window`` × ``window`` square."""

    window: int
    templates: tuple[Template, ...]
    _offset_memo: dict[tuple[int, int], list[IndexArray]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )
    _packed_memo: dict[tuple[int, int], tuple[IndexArray, IndexArray]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )
    _size_memo: dict[tuple[int, int], list[tuple[IndexArray, IndexArray]]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        _validate(self.window, self.templates)

    def __len__(self) -> int:
        return len(self.templates)

    @property
    def index_bits(self) -> int:
        """``n_i = ceil(log2 |Θ|)``: bits that name a template (0 for a one-template codebook)."""
        return math.ceil(math.log2(len(self.templates))) if len(self.templates) > 1 else 0

    def blocks_at(
        self, theta: int, center: tuple[int, int], shape: tuple[int, int]
    ) -> list[IndexArray]:
        """Flat map indices of each block of template ``theta`` for a window at ``center``.

        Cells outside the map are dropped; a block wholly outside the map is an empty array.
        """
        half = self.window // 2
        rows, cols = shape
        r0, c0 = center[0] - half, center[1] - half
        if r0 >= 0 and c0 >= 0 and r0 + self.window <= rows and c0 + self.window <= cols:
            # the whole window is inside the map (the common case): constant offsets per block
            shift = r0 * cols + c0
            return [off + shift for off in self._offsets(theta, cols)]
        out = []
        for block in self.templates[theta].blocks:
            r = block[:, 0] + (center[0] - half)
            c = block[:, 1] + (center[1] - half)
            inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
            out.append((r[inside] * cols + c[inside]).astype(np.int64))
        return out

    def _offsets(self, theta: int, cols: int) -> list[IndexArray]:
        """Each block's flat indices relative to the window's top-left cell, in a map ``cols``
        wide (memoized: the encoder asks for every template at every tick)."""
        key = (theta, cols)
        got = self._offset_memo.get(key)
        if got is None:
            got = [
                (b[:, 0] * cols + b[:, 1]).astype(np.int64) for b in self.templates[theta].blocks
            ]
            self._offset_memo[key] = got
        return got

    def sent_blocks(
        self,
        theta: int,
        center: tuple[int, int],
        shape: tuple[int, int],
        known: npt.NDArray[np.bool_],
    ) -> list[IndexArray]:
        """The blocks of ``theta`` that are actually sent, in template order.

        A block is sent when it has at least one in-map cell the receiver does not know yet
        (``known`` is the receiver's flat mask of cells it knows). Sender and receiver both call
        this with the same ``known`` mask, so they agree on ``k_θ`` without sending it.
        """
        at = self.sent_indices(theta, center, shape, known)
        if at is None:  # the window crosses the map's border
            return [
                b for b in self.blocks_at(theta, center, shape) if b.size and not known[b].all()
            ]
        return self.blocks_of(theta, center, shape, at)

    def blocks_of(
        self, theta: int, center: tuple[int, int], shape: tuple[int, int], at: list[int]
    ) -> list[IndexArray]:
        """The flat map indices of the blocks ``at`` of ``theta``, the window inside the map."""
        offsets, shift = self._offsets(theta, shape[1]), self._shift(center, shape)
        if shift is None:
            raise ValueError(f"the window at {center} leaves the {shape[0]}x{shape[1]} map")
        return [offsets[i] + shift for i in at]

    def sent_indices(
        self,
        theta: int,
        center: tuple[int, int],
        shape: tuple[int, int],
        known: npt.NDArray[np.bool_],
    ) -> list[int] | None:
        """The template indices of :meth:`sent_blocks`, when the whole window lies inside the
        map (the common case: one gather for the whole window); ``None`` when it does not."""
        shift = self._shift(center, shape)
        if shift is None:
            return None
        flat, starts = self._packed(theta, shape[1])
        if not starts.size:
            return []
        unknown = np.add.reduceat(~known[flat + shift], starts)
        return np.flatnonzero(unknown).tolist()

    def block_means(
        self, theta: int, center: tuple[int, int], shape: tuple[int, int], values: FloatArray
    ) -> FloatArray | None:
        """The mean of ``values`` (flat, over the map) on every block of ``theta``, when the
        window lies inside the map (else ``None``): one gather and one ``mean(axis=1)`` per block
        size. A row of a C-ordered matrix is reduced exactly as the 1-D array of its values, so
        each mean has the bits of ``values[block].mean()``."""
        shift = self._shift(center, shape)
        if shift is None:
            return None
        out = np.empty(len(self.templates[theta].blocks))
        for at, offs in self._by_size(theta, shape[1]):
            out[at] = values[offs + shift].mean(axis=1)
        return out

    def _shift(self, center: tuple[int, int], shape: tuple[int, int]) -> int | None:
        """The flat index of the window's top-left cell, if the whole window is in the map."""
        half = self.window // 2
        rows, cols = shape
        r0, c0 = center[0] - half, center[1] - half
        if r0 >= 0 and c0 >= 0 and r0 + self.window <= rows and c0 + self.window <= cols:
            return r0 * cols + c0
        return None

    def _by_size(self, theta: int, cols: int) -> list[tuple[IndexArray, IndexArray]]:
        """The blocks of ``theta`` grouped by size: their indices and their offsets as rows of
        one matrix (memoized)."""
        got = self._size_memo.get((theta, cols))
        if got is None:
            offsets = self._offsets(theta, cols)
            sizes = sorted({o.size for o in offsets})
            got = []
            for size in sizes:
                at = np.array([i for i, o in enumerate(offsets) if o.size == size], dtype=np.int64)
                got.append((at, np.stack([offsets[i] for i in at.tolist()])))
            self._size_memo[(theta, cols)] = got
        return got

    def _packed(self, theta: int, cols: int) -> tuple[IndexArray, IndexArray]:
        """:meth:`_offsets` concatenated, and each block's first position in that concatenation
        (memoized too)."""
        got = self._packed_memo.get((theta, cols))
        if got is None:
            offsets = self._offsets(theta, cols)
            sizes = np.array([o.size for o in offsets], dtype=np.int64)
            starts = np.concatenate(([0], np.cumsum(sizes)[:-1])) if sizes.size else sizes
            flat = np.concatenate(offsets) if offsets else np.zeros(0, np.int64)
            got = self._packed_memo[(theta, cols)] = (flat, starts)
        return got


def _validate(window: int, templates: tuple[Template, ...]) -> None:
    if not (1 <= window <= MAX_WINDOW and window % 2 == 1):
        raise CodebookError(f"window must be odd and in [1, {MAX_WINDOW}], got {window}")
    if not 1 <= len(templates) <= MAX_TEMPLATES:
        raise CodebookError(
            f"a codebook holds 1 to {MAX_TEMPLATES} templates, got {len(templates)}"
        )
    names = [t.name for t in templates]
    if len(set(names)) != len(names):
        raise CodebookError(f"template names must be unique, got {names}")
    if sum(not t.blocks for t in templates) > 1:
        raise CodebookError(
            "more than one template has no blocks; keep one (they would all send nothing)"
        )
    for t in templates:
        seen = np.zeros((window, window), dtype=bool)
        for j, b in enumerate(t.blocks):
            if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] == 0:
                raise CodebookError(
                    f"template {t.name!r} block {j}: need a non-empty [[r, c], ...]"
                )
            if b.min() < 0 or b.max() >= window:
                raise CodebookError(
                    f"template {t.name!r} block {j} leaves the {window}x{window} window: "
                    f"offsets must be in [0, {window - 1}]"
                )
            if seen[b[:, 0], b[:, 1]].any() or len({tuple(x) for x in b.tolist()}) != len(b):
                raise CodebookError(
                    f"template {t.name!r} block {j} overlaps another block: blocks must be disjoint"
                )
            seen[b[:, 0], b[:, 1]] = True


def codebook_from_dict(doc: Any, source: str = "<dict>") -> Codebook:
    """Build a validated codebook from its JSON document."""
    if not isinstance(doc, dict) or doc.get("format") != CODEBOOK_FORMAT:
        raise CodebookError(f'{source}: not a codebook, expected "format": "{CODEBOOK_FORMAT}"')
    _check_shape(doc, source)
    try:
        window = int(doc["window"])
        templates = tuple(
            Template(
                name=str(t["name"]),
                blocks=tuple(np.asarray(b, dtype=np.int64).reshape(-1, 2) for b in t["blocks"]),
                description=str(t.get("description", "")),
            )
            for t in doc["templates"]
        )
    except (KeyError, TypeError, ValueError) as exn:
        raise CodebookError(
            f"{source}: malformed codebook ({exn!r}); see {CODEBOOK_FORMAT}"
        ) from exn
    try:
        return Codebook(window=window, templates=templates)
    except CodebookError as exn:
        raise CodebookError(f"{source}: {exn}") from None


def _check_shape(doc: dict[str, Any], source: str) -> None:
    """The document's types and counts, before any array is built from it: ``window`` an
    integer in range, at most ``MAX_TEMPLATES`` templates, each a map with a text ``name`` and
    at most ``window²`` blocks of at most ``window²`` ``[row, column]`` integer pairs."""

    def bad(what: str) -> CodebookError:
        return CodebookError(f"{source}: malformed codebook: {what}; see {CODEBOOK_FORMAT}")

    window = doc.get("window")
    if isinstance(window, bool) or not isinstance(window, int) or not 1 <= window <= MAX_WINDOW:
        raise bad(f"window must be an odd integer in [1, {MAX_WINDOW}], got {str(window)[:20]!r}")
    templates = doc.get("templates")
    if not isinstance(templates, list) or not 1 <= len(templates) <= MAX_TEMPLATES:
        raise bad(f"templates must be a list of 1 to {MAX_TEMPLATES} templates")
    cells = window * window
    for i, t in enumerate(templates):
        if not isinstance(t, dict) or not isinstance(t.get("name"), str):
            raise bad(f"templates[{i}] must be a map with a text name")
        blocks = t.get("blocks")
        if not isinstance(blocks, list) or len(blocks) > cells:
            raise bad(f"templates[{i}].blocks must be a list of at most {cells} blocks")
        for j, b in enumerate(blocks):
            if not isinstance(b, list) or not 1 <= len(b) <= cells:
                raise bad(f"templates[{i}].blocks[{j}] must be a list of 1 to {cells} cells")
            for p in b:
                if not (
                    isinstance(p, list)
                    and len(p) == 2
                    and all(isinstance(v, int) and not isinstance(v, bool) for v in p)
                ):
                    raise bad(
                        f"templates[{i}].blocks[{j}] holds {str(p)[:20]!r}, not [row, column]"
                    )


def codebook_to_dict(cb: Codebook) -> dict[str, Any]:
    """The JSON document of a codebook (inverse of :func:`codebook_from_dict`)."""
    return {
        "format": CODEBOOK_FORMAT,
        "window": cb.window,
        "templates": [
            {"name": t.name, "description": t.description, "blocks": [b.tolist() for b in t.blocks]}
            for t in cb.templates
        ],
    }


def load_codebook(source: str | Path = DEFAULT_CODEBOOK) -> Codebook:
    """Load ``"default"`` (the packaged codebook) or a codebook JSON file."""
    if str(source) == DEFAULT_CODEBOOK:
        text = resources.files("protocol").joinpath("data/default_codebook.json").read_text()
        return codebook_from_dict(json.loads(text), "default codebook")
    path = Path(source)
    try:
        with open(path, "rb") as fh:  # bounded: a path such as /dev/zero is never read whole
            data = fh.read(MAX_CODEBOOK_BYTES + 1)
    except OSError as exn:
        raise CodebookError(f"cannot read codebook {path}: {exn.strerror}; check the path") from exn
    if len(data) > MAX_CODEBOOK_BYTES:
        raise CodebookError(
            f"{path}: over {MAX_CODEBOOK_BYTES} bytes, not a codebook (the default is 3 kB); "
            "check the path"
        )
    try:
        doc = json.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exn:
        raise CodebookError(f"{path}: not UTF-8 text (at byte {exn.start}); fix the file") from None
    except json.JSONDecodeError as exn:
        raise CodebookError(f"{path}: not JSON ({exn}); fix the file") from None
    except RecursionError:
        raise CodebookError(
            f"{path}: not a codebook (JSON nested too deeply); fix the file"
        ) from None
    return codebook_from_dict(doc, str(path))


NOTHING = "nothing"


def with_nothing(cb: Codebook) -> Codebook:
    """``cb`` with a last template that sends no value (``k_θ = 0``, ``n_θ = n_i``), unless one
    already has no blocks: with it, not sending is always a choice (the route-aware encoder)."""
    if any(not t.blocks for t in cb.templates):
        return cb
    name = NOTHING
    while name in {t.name for t in cb.templates}:
        name += "_"
    return Codebook(cb.window, cb.templates + (Template(name, (), "sends no value"),))


def full_resolution(window: int) -> Codebook:
    """The one-template codebook of the FI strategy: every cell on its own."""
    cells = tuple(np.array([[r, c]], dtype=np.int64) for r in range(window) for c in range(window))
    return Codebook(window=window, templates=(Template("full", cells, "every cell"),))
