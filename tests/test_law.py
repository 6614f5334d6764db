"""The size and value law of every Abstraction an experiment produces (issue 3).

For every payload the Supporter sends in a real (short) episode: ``len(payload) == ceil(n_θ / 8)``
with ``n_θ = k_θ·n_m + n_i`` and ``k_θ`` derived on the Seeker's side from what it knew, and the
levels decoded with the Seeker's context are the quantized means of the *true* map over the
blocks sent. The episode's reported bits are the sum of those ``n_θ``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from protocol.config import RunConfig
from protocol.messages import decode_abstraction
from protocol.quantize import quantize
from seeker.agent import SeekerAgent
from supporter.agent import Sent, SupporterAgent
from tools.experiments.inprocess import InProcessRobots
from world.episode import Episode, lockstep, run_config
from world.mapsource import build_map
from world.scenario import load_scenario

ROUTE_TICKS = 15


@dataclass
class Seen:
    """One abstraction as it travelled: the bytes, what the Supporter reported, and the Seeker's
    context when it decoded them."""

    tick: int
    known: np.ndarray
    payload: bytes
    sent: Sent | None = None


def _run(
    mode: str, monkeypatch: pytest.MonkeyPatch
) -> tuple[RunConfig, np.ndarray, list[Seen], Episode]:
    scen = load_scenario("maze").replace(max_steps=60)
    scen = scen.replace(supporter_route=scen.supporter_route[:ROUTE_TICKS])
    cfg = run_config(scen, mode)
    seen: list[Seen] = []
    sent: list[Sent] = []
    on_path, on_abstractions = SupporterAgent.on_path, SeekerAgent.on_abstractions

    def spy_path(self: SupporterAgent, payload: bytes, seeker: int = 0) -> Sent:
        out = on_path(self, payload, seeker)
        sent.append(out)
        return out

    def spy_abstractions(self: SeekerAgent, got: list[tuple[int, bytes]]) -> Any:
        ((_, payload),) = got  # a pair: one Supporter
        seen.append(Seen(self.tick, self.knowledge.known.copy(), payload))
        return on_abstractions(self, got)

    monkeypatch.setattr(SupporterAgent, "on_path", spy_path)
    monkeypatch.setattr(SeekerAgent, "on_abstractions", spy_abstractions)
    ep = lockstep(scen, cfg, InProcessRobots(cfg))
    assert len(seen) == len(sent) == ROUTE_TICKS
    for s, out in zip(seen, sent, strict=True):
        s.sent = out
    return cfg, np.asarray(build_map(scen.map), dtype=np.float64).ravel(), seen, ep


@pytest.mark.parametrize("mode", ["as", "fi"])
def test_every_abstraction_obeys_the_law(mode: str, monkeypatch: pytest.MonkeyPatch) -> None:
    cfg, truth, seen, ep = _run(mode, monkeypatch)
    cb, n_m = cfg.active_codebook, cfg.n_m
    n_i = cb.index_bits
    total_bits = 0
    for s in seen:
        assert s.sent is not None and s.sent.payload == s.payload
        center = cfg.supporter_route[s.tick]

        def k_of(theta: int, center: tuple[int, int] = center, known: np.ndarray = s.known) -> int:
            return len(cb.sent_blocks(theta, center, cfg.shape, known))

        m = decode_abstraction(s.payload, n_i, n_m, len(cb), k_of)
        blocks = cb.sent_blocks(m.theta, center, cfg.shape, s.known)
        n_theta = len(blocks) * n_m + n_i
        assert len(s.payload) == math.ceil(n_theta / 8), f"tick {s.tick}"
        assert (s.sent.theta, s.sent.bits) == (m.theta, n_theta), f"tick {s.tick}"
        means = np.array([truth[b].mean() for b in blocks])
        assert m.levels == tuple(int(q) for q in quantize(means, n_m)), f"tick {s.tick}"
        total_bits += n_theta
    # the episode reports exactly these bits and bytes
    assert ep.paper_bits == total_bits
    assert ep.payload_bytes == sum(len(s.payload) for s in seen)
    assert ep.payloads == [s.payload for s in seen]
    if mode == "as":  # the law was exercised on more than one template
        assert len({s.sent.theta for s in seen if s.sent is not None}) > 1
    else:  # FI sends only the new cells: fewer than the whole window once the Seeker knows some
        assert n_i == 0 and any(len(s.payload) * 8 < 49 * n_m for s in seen)
