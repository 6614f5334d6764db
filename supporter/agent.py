"""The sans-IO Supporter: sensed windows and Seeker paths in, abstraction payloads out.

It keeps ``sensed`` (x̃, NaN where never sensed) and a *mirror* of the Seeker's knowledge, built
from the same messages the Seeker gets, so its encoder predicts the Seeker's decoder exactly.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from protocol.config import RunConfig
from protocol.decoder import Decoder
from protocol.errors import SolverError
from protocol.knowledge import Knowledge
from protocol.messages import Abstraction, decode_path, encode_abstraction
from protocol.window import window_cells

from .encoder import choose, prefetch
from .weights import path_weights

Cell = tuple[int, int]
_STEPS = ((-1, 0), (1, 0), (0, -1), (0, 1))
log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class Sent:
    """One abstraction sent: payload bytes, θ and ``n_θ`` (bits before padding)."""

    payload: bytes
    theta: int
    bits: int


class SupporterAgent:
    def __init__(self, cfg: RunConfig) -> None:
        self.cfg = cfg
        self.codebook = cfg.active_codebook
        n = cfg.shape[0] * cfg.shape[1]
        self.sensed = np.full(n, np.nan)
        self.mirror = Knowledge(cfg.shape, cfg.n_m)
        self.decoder = Decoder()
        self.position: Cell | None = None

    def on_sense(self, tick: int, position: Cell, values: npt.ArrayLike) -> None:
        """Its own window at ``tick`` (true values, row-major over the in-map cells)."""
        cells = window_cells(position, self.cfg.supporter_window, self.cfg.shape)
        self.position = position
        self.sensed[cells] = values
        self.mirror.fill_values(self.sensed)

    def prefetch(self) -> None:
        """Decode, before the Seeker's path is here, the candidate :func:`choose` decodes first.

        The decode goes into the decoder's content-keyed cache. When the Seeker's new
        measurement (known only from its path) fixes no cell of any row, the components are the
        same then and :meth:`on_path` finds them there; otherwise nothing is reused. Either way
        the choice and the bytes are the same as without it.
        """
        if self.position is None:
            raise RuntimeError("prefetch before on_sense: the Supporter has not sensed yet")
        try:
            prefetch(self.codebook, self.position, self.mirror, self.decoder, self.sensed)
        except SolverError:  # speculative work must never end a run: on_path decides for real
            log.debug("prefetch: the speculative decode failed", exc_info=True)

    def on_path(self, payload: bytes) -> Sent:
        """The Seeker's current path π*_t; returns the abstraction to send (Algorithm 1)."""
        if self.position is None:
            raise RuntimeError("on_path before on_sense: the Supporter has not sensed yet")
        path = decode_path(payload, self.cfg.shape)
        seeker_cells = window_cells(path.start, self.cfg.seeker_window, self.cfg.shape)
        # lines 1–3: what the Seeker just measured becomes exact in the mirror
        self.mirror.measure(seeker_cells, self.sensed[seeker_cells])
        cells = [path.start]
        for m in path.moves:
            dr, dc = _STEPS[m]
            cells.append((cells[-1][0] + dr, cells[-1][1] + dc))
        w = path_weights(cells, self.cfg.shape, self.cfg.sigma)
        choice = choose(
            self.codebook,
            self.position,
            self.mirror,
            self.decoder,
            self.sensed,
            w,
            self.cfg.active_lambda0,
        )
        self.mirror.add_rows(choice.blocks, choice.levels)
        payload_out, bits = encode_abstraction(
            Abstraction(choice.theta, tuple(int(q) for q in choice.levels)),
            self.codebook.index_bits,
            self.cfg.n_m,
        )
        return Sent(payload_out, choice.theta, bits)
