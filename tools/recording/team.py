"""A team's recording (docs/protocol.md, "Teams"): per-link accounting and replay verification.

A team's messages are read by key, not by place in the file: each robot's inputs and outputs are
on keys of their own (``sense/seeker/1``, ``path/seeker/1``,
``abstraction/supporter/2/seeker/1``, ``move/seeker/1``), in order per key. :func:`accounting`
decodes every link's abstractions as their Seeker did (``protocol.link.SeekerModel``, one per
Seeker: its measurement of tick t, then the tick's abstractions in Supporter index order) and
counts the law's bits per link and in total. :func:`verify` runs every robot's sans-IO agent
again on the inputs the recording holds for it and compares what it sends with what was
recorded, byte for byte: each Seeker's Paths and Moves, each Supporter's abstractions.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

from protocol import control, keys
from protocol.errors import ProtocolError
from protocol.link import SeekerModel
from seeker.agent import SeekerAgent
from supporter.agent import SupporterAgent

from .model import Recording, RecordingError

Link = tuple[int, int]


@dataclass
class TeamInfo:
    """Per link (Supporter j, Seeker i): abstractions, Σ n_θ, payload bytes; per Seeker: ticks."""

    links: dict[Link, dict[str, int]] = field(default_factory=dict)
    seekers: dict[int, int] = field(default_factory=dict)  # Seeker -> ticks recorded
    paper_bits: int = 0
    payload_bytes: int = 0
    summary_agrees: bool | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "links": {f"supporter/{j}->seeker/{i}": v for (j, i), v in sorted(self.links.items())},
            "seekers": {f"seeker/{i}": n for i, n in sorted(self.seekers.items())},
            "paper_bits": self.paper_bits,
            "payload_bytes": self.payload_bytes,
            "summary_agrees": self.summary_agrees,
        }


def _by_key(rec: Recording) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = defaultdict(list)
    for m in rec.messages:
        out[m.suffix].append(m.data)
    return out


def _names(rec: Recording) -> tuple[list[str], list[str]]:
    cfg = rec.config
    return (
        [keys.robot("seeker", i, True) for i in range(len(cfg.seekers))],
        [keys.robot("supporter", j, True) for j in range(cfg.supporters)],
    )


def _senses(got: dict[str, list[bytes]], name: str) -> list[control.Sense]:
    """A robot's Senses by tick (a Sense sent again after an outage is not recorded twice)."""
    out: list[control.Sense] = []
    for data in got.get(f"sense/{name}", []):
        m = control.decode(data)
        if not isinstance(m, control.Sense) or m.tick != len(out):
            raise RecordingError(f"sense/{name}: expected the Sense of tick {len(out)}, got {m}")
        out.append(m)
    return out


def accounting(rec: Recording) -> TeamInfo:
    """Every link's bits, decoded as its Seeker decoded them (module docstring)."""
    cfg = rec.config
    got = _by_key(rec)
    seekers, supporters = _names(rec)
    out = TeamInfo()
    for i, name in enumerate(seekers):
        model = SeekerModel(cfg, i)
        senses = _senses(got, name)
        out.seekers[i] = len(senses)
        sent = {j: got.get(f"abstraction/{s}/{name}", []) for j, s in enumerate(supporters)}
        for s in senses:
            model.seeker_at(s.pos)
            helpers = cfg.helpers(s.tick)
            tick = [(j, sent[j][s.tick]) for j in helpers if s.tick < len(sent[j])]
            if len(tick) < len(helpers):
                break  # the recording ends inside this tick
            for (j, payload), r in zip(tick, model.abstractions(s.tick, tick), strict=True):
                link = out.links.setdefault(
                    (j, i), {"abstractions": 0, "paper_bits": 0, "payload_bytes": 0}
                )
                link["abstractions"] += 1
                link["paper_bits"] += r.bits
                link["payload_bytes"] += len(payload)
                out.paper_bits += r.bits
                out.payload_bytes += len(payload)
    if rec.summary is not None:
        # compared as the strings the writer wrote: a damaged value is a disagreement, not a crash
        written = rec.summary
        out.summary_agrees = written.get("paper_bits") == str(out.paper_bits) and all(
            written.get(f"supporter/{j}->seeker/{i}.paper_bits") == str(v["paper_bits"])
            for (j, i), v in out.links.items()
        )
    return out


@dataclass
class TeamVerdict:
    messages: int = 0  # robot messages reproduced byte for byte
    divergence: str | None = None


def verify(rec: Recording) -> TeamVerdict:
    """Every robot again on its recorded inputs: what it sends must be what was recorded (a
    recorded input its robot could not have decoded is a divergence too)."""
    v = TeamVerdict()
    try:
        _verify(rec, v)
    except ProtocolError as exn:
        v.divergence = v.divergence or f"an undecodable input: {exn}"
    return v


def _verify(rec: Recording, v: TeamVerdict) -> None:
    cfg = rec.config
    got = _by_key(rec)
    seekers, supporters = _names(rec)

    def same(key: str, n: int, payload: bytes) -> bool:
        recorded = got.get(key, [])
        if n >= len(recorded) or recorded[n] != payload:
            v.divergence = f"{key} message {n}"
            return False
        v.messages += 1
        return True

    for i, name in enumerate(seekers):
        agent = SeekerAgent(cfg, i)
        for s in _senses(got, name):
            path = agent.on_sense(s.tick, s.pos, s.values)
            helpers = cfg.helpers(s.tick)
            if helpers:
                if not same(f"path/{name}", s.tick, path):
                    return
                links = [got.get(f"abstraction/{supporters[j]}/{name}", []) for j in helpers]
                if any(s.tick >= len(x) for x in links):
                    break  # the recording ends inside this tick
                agent.on_abstractions([(j, x[s.tick]) for j, x in zip(helpers, links, strict=True)])
            move = control.encode(control.Move(s.tick, agent.next_move()))
            if not same(f"move/{name}", s.tick, move):
                return
    for j, name in enumerate(supporters):
        sup = SupporterAgent(cfg, j)
        paths = [got.get(f"path/{s}", []) for s in seekers]
        going = list(range(len(seekers)))
        for s in _senses(got, name):
            sup.on_sense(s.tick, s.pos, s.values)
            going = [i for i in going if s.tick < len(paths[i])]
            for i in going:
                if not same(
                    f"abstraction/{name}/{seekers[i]}",
                    s.tick,
                    sup.on_path(paths[i][s.tick], i).payload,
                ):
                    return
            for i in going if sup.peers() else []:
                peers = {
                    k: got.get(f"abstraction/{supporters[k]}/{seekers[i]}", []) for k in sup.peers()
                }
                if any(s.tick >= len(x) for x in peers.values()):
                    return  # the recording ends inside this tick
                sup.on_peers(i, {k: x[s.tick] for k, x in peers.items()})
            going = [i for i in going if not sup.links[i].done]
