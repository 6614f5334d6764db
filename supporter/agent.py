"""The sans-IO Supporter: sensed windows and Seeker paths in, abstraction payloads out.

It keeps ``sensed`` (x̃, NaN where never sensed) and a *mirror* of the Seeker's knowledge, built
from the same messages the Seeker gets, so its encoder predicts the Seeker's decoder exactly.

In a team it keeps one link per Seeker (:class:`Link`): a mirror of that Seeker's knowledge, the
path it guesses the Seeker sends next, and this tick's choice. Every Supporter chooses against
the Seeker's knowledge at the start of the tick; the tick's abstractions from every Supporter to
that Seeker (the others' heard on the network, :meth:`SupporterAgent.on_peers`) are then added to
the mirror in Supporter index order, as the Seeker adds them (``protocol.link.add_tick``). Alone
(a pair, or the only Supporter still flying) its own rows go in at once, as they always did.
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
from protocol.link import read_abstraction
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


@dataclass(slots=True)
class Link:
    """What the Supporter keeps for one Seeker."""

    seeker: int
    window: int  # the Seeker's window side
    goal: Cell
    mirror: Knowledge  # the Seeker's knowledge, as the Seeker has it
    guess: list[Cell]  # the path the Seeker will likely send next: the rest of its last one
    ready: _Speculation | None = None
    sent: Sent | None = None  # this tick's abstraction while the others' are awaited
    done: bool = False  # the Seeker took its last step (a path of one move onto its goal)


class SupporterAgent:
    """Supporter ``index`` of the run (0 in a pair), serving every Seeker over its own link."""

    def __init__(self, cfg: RunConfig, index: int = 0) -> None:
        self.cfg = cfg
        self.index = index
        self.route = cfg.routes[index]
        self.codebook = cfg.active_codebook
        n = cfg.shape[0] * cfg.shape[1]
        self.sensed = np.full(n, np.nan)
        self.sensed_cells = np.zeros(0, dtype=np.int64)  # where ``sensed`` is finite, sorted
        self.links = [
            Link(i, s.window, s.goal, Knowledge(cfg.shape, cfg.n_m), [s.start])
            for i, s in enumerate(cfg.seekers)
        ]
        self.decoder = Decoder()
        self.position: Cell | None = None
        self.tick = -1
        self.opaque_rows = 0  # the other Supporters' rows it could only mark (on_peers)
        # the scout route (protocol.scout; a pair): the same cells the Seeker computes for it
        self.scout: Scout | None = None
        if cfg.route == "scout":
            self.scout = Scout(cfg.shape, cfg.supporter_window, cfg.speed, [self.route[0]])

    @property
    def mirror(self) -> Knowledge:
        """The mirror of Seeker 0 (the pair's Seeker)."""
        return self.links[0].mirror

    @property
    def guess(self) -> list[Cell]:
        return self.links[0].guess

    def on_sense(self, tick: int, position: Cell, values: npt.ArrayLike) -> None:
        """Its own window at ``tick`` (true values, row-major over the in-map cells)."""
        if self.scout is not None and self.scout.positions[tick : tick + 1] != [position]:
            raise DecodeError(
                f"tick {tick}: the world senses the Supporter at {list(position)}, but the scout "
                f"route put it at {self.scout.positions[tick : tick + 1]}"
            )
        cells = window_cells(position, self.cfg.supporter_window, self.cfg.shape)
        self.position, self.tick = position, tick
        self.sensed[cells] = values
        new = np.setdiff1d(cells, self.sensed_cells)
        self.sensed_cells = np.union1d(self.sensed_cells, new)
        for link in self.links:
            link.ready = None  # speculation is over the previous window
            link.mirror.fill_values(self.sensed, new)

    def speculate(self, seekers: list[int] | None = None) -> Iterator[None]:
        """Work for the time the Seekers' paths are on their way, one unit per step, link by
        link in Seeker order (:meth:`_speculate`); ``seekers``: the links whose path has not
        come yet (default every link still going)."""
        if self.position is None:
            raise RuntimeError("speculate before on_sense: the Supporter has not sensed yet")
        for link in self.links:
            if not link.done and link.sent is None and (seekers is None or link.seeker in seekers):
                yield from self._speculate(link)

    def _speculate(self, link: Link) -> Iterator[None]:
        """The Seeker usually moved along the path it sent last tick, so the Supporter guesses it
        stands on that path's second cell and will send the rest of it. It applies what the
        Seeker would have measured there to a copy of the mirror, runs the choice against the
        guessed path, then decodes every other template (:func:`encoder.decode_all`). When the
        path comes, :meth:`on_path` takes the copy if the path starts at the guess, and the
        choice too if it is the guessed path; otherwise it discards them. Either way the choice
        and the bytes are the same as without speculating; stopping at any step is safe.
        """
        assert self.position is not None
        cells = link.guess
        mirror = link.mirror.copy()
        seen = window_cells(cells[0], link.window, self.cfg.shape)
        mirror.measure(seen, self.sensed[seen])
        try:
            ready = candidates(self.codebook, self.position, mirror, self.decoder, self.sensed)
            link.ready = spec = _Speculation(cells, ready)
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

    def _choose(
        self, ready: Candidates, w: npt.NDArray[np.float64], cells: list[Cell], goal: Cell
    ) -> Choice:
        lam = self.cfg.active_lambda0
        if self._method in ("route", "guarded"):
            cfg = self.cfg
            ctx = RouteContext(tuple(cells), goal, cfg.a, cfg.epsilon, cfg.walls)
            guard = self._method == "guarded"
            return choose_route(
                ready, self.decoder, self.sensed, w, lam, ctx, self.sensed_cells, guard
            )
        return choose_from(ready, self.decoder, self.sensed, w, lam, self.sensed_cells)

    def on_path(self, payload: bytes, seeker: int = 0) -> Sent:
        """Seeker ``seeker``'s current path π*_t; returns the abstraction to send it
        (Algorithm 1). Its rows enter the mirror now if this Supporter is the tick's only one,
        else with the others' in :meth:`on_peers`."""
        if self.position is None:
            raise RuntimeError("on_path before on_sense: the Supporter has not sensed yet")
        link = self.links[seeker]
        if link.sent is not None:
            raise RuntimeError(
                f"tick {self.tick}: a second path from seeker {seeker} before the others' "
                "abstractions to it came"
            )
        path = decode_path(payload, self.cfg.shape)
        cells = [path.start]
        for m in path.moves:
            dr, dc = _STEPS[m]
            cells.append((cells[-1][0] + dr, cells[-1][1] + dc))
        spec, link.ready = link.ready, None
        if spec is not None and spec.cells[0] == path.start:
            # speculate() measured the same cells on a copy of the mirror: take it
            link.mirror, ready = spec.ready.mirror, spec.ready
        else:
            # lines 1–3: what the Seeker just measured becomes exact in the mirror
            seeker_cells = window_cells(path.start, link.window, self.cfg.shape)
            link.mirror.measure(seeker_cells, self.sensed[seeker_cells])
            ready = candidates(self.codebook, self.position, link.mirror, self.decoder, self.sensed)
            spec = None
        link.guess = cells[1:] or cells
        # a path of one move onto the goal is the Seeker's last step (its plan cannot change:
        # the goal is measured and every other way is longer)
        link.done = len(cells) == 2 and cells[1] == link.goal
        if spec is not None and spec.choice is not None and spec.cells == cells:
            choice = spec.choice  # the same computation, already done
        else:
            w = path_weights_at(cells, self.sensed_cells, self.cfg.shape, self.cfg.sigma)
            choice = self._choose(ready, w, cells, link.goal)
        payload_out, bits = encode_abstraction(
            Abstraction(choice.theta, tuple(int(q) for q in choice.levels)),
            self.codebook.index_bits,
            self.cfg.n_m,
        )
        sent = Sent(payload_out, choice.theta, bits)
        if self.cfg.helpers(self.tick) == (self.index,):
            link.mirror.add_rows(choice.blocks, choice.levels)
            if self.scout is not None and self.tick + 1 < self.cfg.t_max:
                # the scout's next cell: the mirror is now the Seeker's known mask (a pair)
                nxt = self.scout.advance(cells, link.mirror.known)
                sent = Sent(payload_out, choice.theta, bits, nxt)
        else:
            link.sent = sent
        return sent

    def peers(self) -> tuple[int, ...]:
        """The other Supporters whose abstractions of this tick each link awaits."""
        return tuple(j for j in self.cfg.helpers(self.tick) if j != self.index)

    def on_peers(self, seeker: int, got: dict[int, bytes]) -> None:
        """The other Supporters' abstractions of this tick to Seeker ``seeker`` (index →
        payload, every one of :meth:`peers`): all of the tick's rows enter the mirror, read
        against the knowledge at the tick's start, in Supporter index order (raises
        ``DecodeError`` on bad bytes)."""
        link = self.links[seeker]
        if link.sent is None:
            raise RuntimeError(
                f"tick {self.tick}: the others' abstractions before seeker {seeker}'s path"
            )
        if set(got) != set(self.peers()):
            raise RuntimeError(
                f"tick {self.tick}: abstractions from supporters {sorted(got)}, expected "
                f"{list(self.peers())}"
            )
        mirror, known = link.mirror, link.mirror.known.copy()
        rows = []
        for j in self.cfg.helpers(self.tick):
            payload = link.sent.payload if j == self.index else got[j]
            rows.append(
                (
                    j,
                    read_abstraction(
                        self.cfg, self.codebook, self.cfg.routes[j][self.tick], known, payload
                    ),
                )
            )
        for j, r in rows:
            if j == self.index:
                mirror.add_rows(r.blocks, r.levels)
                continue
            # a row over a cell this Supporter never sensed cannot be evaluated here once the
            # Seeker measures that cell (its value is unknown): it only marks what it describes
            ok = [bool(np.isfinite(self.sensed[b]).all()) for b in r.blocks]
            mirror.add_rows(
                [b for b, k in zip(r.blocks, ok, strict=True) if k],
                [q for q, k in zip(r.levels, ok, strict=True) if k],
            )
            mirror.mark_described([b for b, k in zip(r.blocks, ok, strict=True) if not k])
            self.opaque_rows += ok.count(False)
        link.sent = None
