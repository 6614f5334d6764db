"""The decoding side of the link: what the Seeker knows, tracked from the messages alone.

The Seeker agent uses it to apply what it receives; the world uses the same object to account
for every abstraction it routes (θ, k_θ, n_θ are recomputed from the bytes), and offline tools
use it to replay a recording. Sans-IO: positions, values and payloads in, decoded data out.

In a team, Seeker i hears one abstraction per Supporter each tick. They are read in Supporter
index order, all against the knowledge at the tick's start (after the Seeker's own measurement):
every Supporter chose its blocks against that knowledge, in parallel, not knowing what the others
send. Only then are their rows added, in index order (docs/protocol.md, "Teams"). With one
Supporter this is the pair's rule.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .codebook import Codebook, IndexArray
from .config import RunConfig
from .knowledge import Knowledge
from .messages import decode_abstraction
from .window import window_cells

Cell = tuple[int, int]


@dataclass(frozen=True, slots=True)
class Received:
    """A decoded abstraction: θ, the levels, the blocks they describe and ``n_θ``."""

    theta: int
    levels: tuple[int, ...]
    blocks: list[IndexArray]
    bits: int


def read_abstraction(
    cfg: RunConfig, codebook: Codebook, center: Cell, known: npt.NDArray[np.bool_], payload: bytes
) -> Received:
    """Decode one abstraction about the window at ``center`` against the ``known`` mask (which
    blocks were worth sending); raises ``DecodeError``. Nothing is added to any knowledge."""

    def k_of(theta: int) -> int:
        return len(codebook.sent_blocks(theta, center, cfg.shape, known))

    msg = decode_abstraction(payload, codebook.index_bits, cfg.n_m, len(codebook), k_of)
    blocks = codebook.sent_blocks(msg.theta, center, cfg.shape, known)
    return Received(msg.theta, msg.levels, blocks, codebook.index_bits + len(blocks) * cfg.n_m)


def add_tick(
    cfg: RunConfig,
    codebook: Codebook,
    knowledge: Knowledge,
    tick: int,
    got: list[tuple[int, bytes]],
) -> list[Received]:
    """A tick's abstractions to one Seeker, ``(supporter index, payload)`` in index order: all
    read against ``knowledge`` as it is now, then their rows added in that order (module
    docstring). Nothing is added when any of them fails to decode."""
    known = knowledge.known if len(got) < 2 else knowledge.known.copy()
    out = [read_abstraction(cfg, codebook, cfg.routes[j][tick], known, p) for j, p in got]
    for r in out:
        knowledge.add_rows(r.blocks, r.levels)
    return out


class SeekerModel:
    """Seeker ``index``'s knowledge (exact cells + rows), updated from windows and abstractions."""

    def __init__(self, cfg: RunConfig, index: int = 0) -> None:
        self.cfg = cfg
        self.index = index
        self.window = cfg.seekers[index].window
        self.codebook = cfg.active_codebook
        self.knowledge = Knowledge(cfg.shape, cfg.n_m)

    def seeker_at(self, pos: Cell, values: npt.ArrayLike | None = None) -> npt.NDArray[np.int64]:
        """The Seeker measured its window at ``pos`` (values may be unknown to the caller)."""
        cells = window_cells(pos, self.window, self.cfg.shape)
        self.knowledge.measure(cells, np.nan if values is None else values)
        return cells

    def abstraction(self, tick: int, payload: bytes) -> Received:
        """Decode Supporter 0's abstraction of ``tick`` (raises ``DecodeError``), add its rows."""
        return self.abstractions(tick, [(0, payload)])[0]

    def abstractions(self, tick: int, got: list[tuple[int, bytes]]) -> list[Received]:
        """A tick's abstractions from the Supporters, ``(index, payload)`` in index order
        (:func:`add_tick`)."""
        return add_tick(self.cfg, self.codebook, self.knowledge, tick, got)
