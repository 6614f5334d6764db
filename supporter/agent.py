"""The sans-IO Supporter: sensed windows and Seeker paths in, abstraction payloads out.

It keeps ``sensed`` (x̃, NaN where never sensed) and a *mirror* of the Seeker's knowledge, built
from the same messages the Seeker gets, so its encoder predicts the Seeker's decoder exactly.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from protocol.config import RunConfig
from protocol.decoder import Decoder
from protocol.errors import DecodeError, SolverError
from protocol.knowledge import Knowledge
from protocol.messages import Abstraction, decode_path, encode_abstraction
from protocol.scout import Scout
from protocol.window import window_cells

from .encoder import Candidates, Choice, candidates, choose_from, choose_steps, decode_all
from .route_aware import RouteContext, choose_route
from .weights import path_weights_at

Cell = tuple[int, int]
_STEPS = ((-1, 0), (1, 0), (0, -1), (0, 1))
log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class Sent:
    """One abstraction sent: payload bytes, θ and ``n_θ`` (bits before padding); under the scout
    route also the cell the Supporter flies to for the next tick (None on its route's last)."""

    payload: bytes
    theta: int
    bits: int
    fly: Cell | None = None


@dataclass(slots=True)
class _Speculation:
    """What :meth:`SupporterAgent.speculate` computed for a guessed path (``cells``)."""

    cells: list[Cell]
    ready: Candidates
    choice: Choice | None = None


class SupporterAgent:
    def __init__(self, cfg: RunConfig) -> None:
        self.cfg = cfg
        self.codebook = cfg.active_codebook
        n = cfg.shape[0] * cfg.shape[1]
        self.sensed = np.full(n, np.nan)
        self.sensed_cells = np.zeros(0, dtype=np.int64)  # where ``sensed`` is finite, sorted
        self.mirror = Knowledge(cfg.shape, cfg.n_m)
        self.decoder = Decoder()
        self.position: Cell | None = None
        self.tick = -1
        # the scout route (protocol.scout): the same cells the Seeker computes for it
        self.scout: Scout | None = None
        if cfg.route == "scout":
            self.scout = Scout(cfg.shape, cfg.supporter_window, cfg.speed, [cfg.supporter_route[0]])
        # the path the Seeker will likely send next: the rest of its last one
        self.guess: list[Cell] = [cfg.seeker_start]
        self._ready: _Speculation | None = None

    def on_sense(self, tick: int, position: Cell, values: npt.ArrayLike) -> None:
        """Its own window at ``tick`` (true values, row-major over the in-map cells)."""
        if self.scout is not None and self.scout.positions[tick : tick + 1] != [position]:
            raise DecodeError(
                f"tick {tick}: the world senses the Supporter at {list(position)}, but the scout "
                f"route put it at {self.scout.positions[tick : tick + 1]}"
            )
        cells = window_cells(position, self.cfg.supporter_window, self.cfg.shape)
        self.position, self.tick = position, tick
        self._ready = None  # speculation is over the previous window
        self.sensed[cells] = values
        new = np.setdiff1d(cells, self.sensed_cells)
        self.sensed_cells = np.union1d(self.sensed_cells, new)
        self.mirror.fill_values(self.sensed, new)

    def speculate(self) -> Iterator[None]:
        """Work for the time the Seeker's path is on its way, one unit per step.

        The Seeker usually moved along the path it sent last tick, so the Supporter guesses it
        stands on that path's second cell and will send the rest of it. It applies what the
        Seeker would have measured there to a copy of the mirror, runs the choice against the
        guessed path, then decodes every other template (:func:`encoder.decode_all`). When the
        path comes, :meth:`on_path` takes the copy if the path starts at the guess, and the
        choice too if it is the guessed path; otherwise it discards them. Either way the choice
        and the bytes are the same as without speculating; stopping at any step is safe.
        """
        if self.position is None:
            raise RuntimeError("speculate before on_sense: the Supporter has not sensed yet")
        cells = self.guess
        mirror = self.mirror.copy()
        seen = window_cells(cells[0], self.cfg.seeker_window, self.cfg.shape)
        mirror.measure(seen, self.sensed[seen])
        try:
            ready = candidates(self.codebook, self.position, mirror, self.decoder, self.sensed)
            self._ready = spec = _Speculation(cells, ready)
            yield
            if self._method == "paper":
                w = path_weights_at(cells, self.sensed_cells, self.cfg.shape, self.cfg.sigma)
                spec.choice = yield from choose_steps(
                    ready, self.decoder, self.sensed, w, self.cfg.active_lambda0, self.sensed_cells
                )
            yield from decode_all(ready, self.decoder)
        except SolverError:  # speculative work must never end a run: on_path decides for real
            log.debug("speculate: a speculative decode failed", exc_info=True)

    @property
    def _method(self) -> str:
        """The encoder method (FI is always Algorithm 1 over the full-resolution codebook)."""
        return "paper" if self.cfg.mode == "fi" else self.cfg.method

    def _choose(self, ready: Candidates, w: npt.NDArray[np.float64], cells: list[Cell]) -> Choice:
        lam = self.cfg.active_lambda0
        if self._method in ("route", "guarded"):
            cfg = self.cfg
            ctx = RouteContext(tuple(cells), cfg.goal, cfg.a, cfg.epsilon, cfg.walls)
            guard = self._method == "guarded"
            return choose_route(
                ready, self.decoder, self.sensed, w, lam, ctx, self.sensed_cells, guard
            )
        return choose_from(ready, self.decoder, self.sensed, w, lam, self.sensed_cells)

    def on_path(self, payload: bytes) -> Sent:
        """The Seeker's current path π*_t; returns the abstraction to send (Algorithm 1)."""
        if self.position is None:
            raise RuntimeError("on_path before on_sense: the Supporter has not sensed yet")
        path = decode_path(payload, self.cfg.shape)
        cells = [path.start]
        for m in path.moves:
            dr, dc = _STEPS[m]
            cells.append((cells[-1][0] + dr, cells[-1][1] + dc))
        spec, self._ready = self._ready, None
        if spec is not None and spec.cells[0] == path.start:
            # speculate() measured the same cells on a copy of the mirror: take it
            self.mirror, ready = spec.ready.mirror, spec.ready
        else:
            # lines 1–3: what the Seeker just measured becomes exact in the mirror
            seeker_cells = window_cells(path.start, self.cfg.seeker_window, self.cfg.shape)
            self.mirror.measure(seeker_cells, self.sensed[seeker_cells])
            ready = candidates(self.codebook, self.position, self.mirror, self.decoder, self.sensed)
            spec = None
        self.guess = cells[1:] or cells
        if spec is not None and spec.choice is not None and spec.cells == cells:
            choice = spec.choice  # the same computation, already done
        else:
            w = path_weights_at(cells, self.sensed_cells, self.cfg.shape, self.cfg.sigma)
            choice = self._choose(ready, w, cells)
        self.mirror.add_rows(choice.blocks, choice.levels)
        payload_out, bits = encode_abstraction(
            Abstraction(choice.theta, tuple(int(q) for q in choice.levels)),
            self.codebook.index_bits,
            self.cfg.n_m,
        )
        nxt = None
        if self.scout is not None and self.tick + 1 < self.cfg.t_max:
            nxt = self.scout.advance(cells, self.mirror.known)  # the mirror is the Seeker's mask
        return Sent(payload_out, choice.theta, bits, nxt)
