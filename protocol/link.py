"""The decoding side of the link: what the Seeker knows, tracked from the messages alone.

The Seeker agent uses it to apply what it receives; the world uses the same object to account
for every abstraction it routes (θ, k_θ, n_θ are recomputed from the bytes), and offline tools
use it to replay a recording. Sans-IO: positions, values and payloads in, decoded data out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .codebook import IndexArray
from .config import RunConfig
from .errors import DecodeError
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


class SeekerModel:
    """The Seeker's knowledge (exact cells + rows), updated from windows and abstractions."""

    def __init__(self, cfg: RunConfig) -> None:
        self.cfg = cfg
        self.codebook = cfg.active_codebook
        self.knowledge = Knowledge(cfg.shape, cfg.n_m)
        # where the Supporter is at each tick: the whole fixed route, or the scout's cells so far
        fixed = cfg.route == "fixed"
        self.supporter: list[Cell] = list(cfg.supporter_route if fixed else cfg.supporter_route[:1])

    def supporter_moved(self, cell: Cell) -> None:
        """The scout route's cell of the next tick (``protocol.scout``): its window's centre."""
        self.supporter.append(cell)

    def seeker_at(self, pos: Cell, values: npt.ArrayLike | None = None) -> npt.NDArray[np.int64]:
        """The Seeker measured its window at ``pos`` (values may be unknown to the caller)."""
        cells = window_cells(pos, self.cfg.seeker_window, self.cfg.shape)
        self.knowledge.measure(cells, np.nan if values is None else values)
        return cells

    def abstraction(self, tick: int, payload: bytes) -> Received:
        """Decode the abstraction of ``tick`` (raises ``DecodeError``) and add its rows."""
        if not 0 <= tick < len(self.supporter):
            raise DecodeError(
                f"an abstraction of tick {tick}, but the Supporter's cell is known for ticks "
                f"0..{len(self.supporter) - 1} only"
            )
        center = self.supporter[tick]
        cb, shape, known = self.codebook, self.cfg.shape, self.knowledge.known

        def k_of(theta: int) -> int:
            return len(cb.sent_blocks(theta, center, shape, known))

        msg = decode_abstraction(payload, cb.index_bits, self.cfg.n_m, len(cb), k_of)
        blocks = cb.sent_blocks(msg.theta, center, shape, known)
        self.knowledge.add_rows(blocks, msg.levels)
        return Received(msg.theta, msg.levels, blocks, cb.index_bits + len(blocks) * self.cfg.n_m)
