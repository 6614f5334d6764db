"""A recording is evidence: what each message says must agree with the rest of the recording.

CRCs prove that the bytes are the ones written, not that the writer (or whoever re-sealed the
file) told the truth. These checks read the recording's *meaning* against what it holds
independently — the attached true map, the recorded Hello's config, the recorded Moves and the
recorded payloads — and name, for each disagreement, the message (index, key, byte offset), the
tick and the field. ``commap doctor`` and ``commap replay --verify`` run them.

- **Scenario**: the Hello's config (starts, goal, windows, route, a, ε, σ, n_m, λ₀, method,
  walls) is the recorded scenario's, the mode the metadata's, and the attached true map is the
  one the scenario's generator makes from its seed (a map read from a file cannot be rebuilt
  here: the file may not be on this machine).
- **Senses**: every sensed window is the true map's window at the sensed position: the Seeker's
  at the position its Moves put it (from the start), the Supporter's at its route's cell of the
  tick (the route is in the Hello), ``values`` equal to the attached map's cells exactly (the
  world sends float64 values; msgpack carries them bit for bit).
- **End**: ``steps``, ``reached`` and ``cost`` are those of the recorded Moves walked on the true
  map (eq. ``acc_cost``, summed in the world's order, so equal to the last bit), and ``tick`` is
  the last tick.
- **Bits**: each Abstraction is ``n_θ = k_θ·n_m + n_i`` bits (θ and the blocks sent as the
  normative decoder reads them) padded to ``ceil(n_θ / 8)`` bytes, each Path starts where the
  Seeker is and is ``ceil(path bits / 8)`` bytes; the writer's ``summary`` metadata agrees with
  the figures recomputed from the payloads, key by key (a key missing or unknown is named).
- **Reports**: a robot's TCP counters are what ``tools.runtime.tcpstats`` reads from the
  kernel — all of its counter names or none (``ss`` missing) — and they bound the recorded
  traffic from below: a robot sent at least the payload bytes recorded on its keys and received
  at least those recorded on the keys it subscribes to (the recorder sees each message once;
  Zenoh framing, TCP/IP headers, TLS and repeats only add; a Zenoh ``--config`` that turns on
  transport compression would break this bound), ``bytes_acked`` at most ``bytes_sent`` plus a
  SYN and a FIN per connection (the kernel counts them), and bytes moved over no connection are
  impossible. The summary's ``tcp.*`` keys repeat them; ``repeats`` (messages the world dropped
  as repeats, never recorded) is the writer's own count and is only checked to be one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from protocol.window import window_cells
from world.errors import ScenarioError
from world.mapsource import build_map
from world.scenario import MapSpec

from .info import Decoded, decode_run
from .info import info as run_info
from .model import Msg, Recording, Run

COUNTERS = ("bytes_sent", "bytes_acked", "bytes_received", "segs_out", "segs_in", "connections")
"""The counter names of a Report (``tools.runtime.tcpstats.tcp_counters``), or none at all."""
RECEIVES = {  # what each robot subscribes to, as keys under commap/<run>/
    "seeker": ("hello/seeker", "sense/seeker", "abstraction", "end"),
    "supporter": ("hello/supporter", "sense/supporter", "path", "end"),
}
SENDS = {"seeker": ("path", "move"), "supporter": ("abstraction", "fly")}
SUMMARY_KEYS = (
    "reached",
    "steps",
    "cost",
    "paper_bits",
    "payload_bytes",
    "path_bits",
    "path_bytes",
    "messages",
    "fi_equivalent_bits",
)
WRITER_ONLY = ("repeats",)  # the world's own counts, not in the recording: a count, unchecked
MAX_SHOWN = 40  # characters of a recorded value quoted in a line


@dataclass(frozen=True, slots=True)
class Contradiction:
    """One field of one message that the rest of the recording contradicts."""

    where: str  # the message (or metadata record) and tick, as Recording.where says it
    field: str
    what: str

    def __str__(self) -> str:
        return f"{self.where}: {self.field}: {self.what}"


def _plain(v: Any) -> Any:
    """JSON's lists and Python's tuples compared alike (the scenario went through JSON)."""
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    return v


def _short(v: object) -> str:
    text = repr(v)
    return text if len(text) <= MAX_SHOWN else text[: MAX_SHOWN - 3] + "..."


class _Checker:
    def __init__(self, rec: Recording, run: Run, dec: Decoded) -> None:
        self.rec, self.run, self.dec = rec, run, dec
        self.cfg = rec.config
        self.flat = rec.truth.ravel()
        self.out: list[Contradiction] = []

    def say(self, m: Msg | None, tick: int | None, field: str, what: str) -> None:
        where = self.rec.where(m, tick) if m is not None else f"{self.rec.path}"
        self.out.append(Contradiction(where, field, what))

    def scenario(self) -> None:
        cfg, sc = self.cfg, self.rec.scenario
        where = f"{self.rec.path}: the Hello's config"
        hello = next((m for m in self.rec.messages if m.suffix.startswith("hello/")), None)
        if hello is not None:
            where = self.rec.where(hello)
        for key in (
            "seeker_start",
            "goal",
            "seeker_window",
            "supporter_route",
            "supporter_window",
            "a",
            "epsilon",
            "sigma",
            "n_m",
            "lambda0",
            "method",
            "walls",
        ):
            if key in sc and _plain(sc[key]) != _plain(getattr(cfg, key)):
                shown = _short(_plain(getattr(cfg, key)))
                self.out.append(
                    Contradiction(
                        where,
                        f"config.{key}",
                        f"{shown}, but the recorded scenario says {_short(_plain(sc[key]))}",
                    )
                )
        mode = self.rec.meta.get("mode")
        if mode is not None and mode != cfg.mode:
            self.out.append(
                Contradiction(
                    where, "config.mode", f"{cfg.mode!r}, but the metadata says {_short(mode)}"
                )
            )
        m = sc.get("map")
        if not isinstance(m, dict) or not m.get("generator") or m.get("file"):
            return
        try:
            spec = MapSpec(
                generator=str(m["generator"]),
                size=tuple(m["size"]) if isinstance(m.get("size"), list) else m.get("size"),
                seed=int(m.get("seed", 0)),
                options=dict(m.get("options") or {}),
            )
            made = build_map(spec)
        except (ScenarioError, KeyError, TypeError, ValueError) as exn:
            what = f"its map cannot be built ({str(exn)[:120]})"
            self.out.append(Contradiction(f"{self.rec.path}: metadata 'commap'", "scenario", what))
            return
        truth = self.rec.truth
        if made.shape != truth.shape or not np.array_equal(made, truth):
            n = int((made != truth).sum()) if made.shape == truth.shape else truth.size
            self.out.append(
                Contradiction(
                    f"{self.rec.path}: attachment truth.npy",
                    "values",
                    f"{n} cells differ from the {m['generator']} map of seed {spec.seed} "
                    "the recorded scenario makes",
                )
            )

    def senses(self) -> None:
        cfg = self.cfg
        for i, t in enumerate(self.run.ticks):
            self.window(t.seeker_msg, t.tick, t.seeker.pos, t.seeker.values, cfg.seeker_window)
            at = self.dec.trail[i] if i < len(self.dec.trail) else None
            if at is not None and t.seeker.pos != at:
                self.say(
                    t.seeker_msg,
                    t.tick,
                    "sense.pos",
                    f"{list(t.seeker.pos)}, but the recorded Moves put the Seeker at {list(at)}",
                )
            if t.supporter is not None and t.supporter_msg is not None:
                fixed = cfg.route == "fixed"  # a scout's cells are checked by replay (its Flies)
                if fixed and t.tick < cfg.t_max and t.supporter.pos != cfg.supporter_route[t.tick]:
                    self.say(
                        t.supporter_msg,
                        t.tick,
                        "sense.pos",
                        f"{list(t.supporter.pos)}, but the Supporter's route (in the Hello) is "
                        f"at {list(cfg.supporter_route[t.tick])} in tick {t.tick}",
                    )
                w = cfg.supporter_window
                self.window(t.supporter_msg, t.tick, t.supporter.pos, t.supporter.values, w)

    def window(
        self, m: Msg, tick: int, pos: tuple[int, int], values: tuple[float, ...], size: int
    ) -> None:
        cells = window_cells(pos, size, self.cfg.shape)
        want = self.flat[cells]
        got = np.asarray(values, dtype=np.float64)
        if got.shape != want.shape:
            self.say(
                m,
                tick,
                "sense.values",
                f"{got.size} values, but the {size}x{size} window at {list(pos)} holds "
                f"{want.size} cells of the map",
            )
            return
        bad = np.flatnonzero(got != want)
        if bad.size:
            j = int(bad[0])
            r, c = divmod(int(cells[j]), self.cfg.shape[1])
            self.say(
                m,
                tick,
                f"sense.values[{j}]",
                f"{float(got[j])!r}, but the attached true map's cell [{r}, {c}] is {float(want[j])!r}"
                + (f" ({bad.size} values differ)" if bad.size > 1 else ""),
            )

    def end(self) -> None:
        end, m = self.run.end, self.run.once.get("end")
        if end is None or m is None:
            return
        dec, last = self.dec, (self.run.ticks[-1].tick if self.run.ticks else 0)
        for field, got, want in (
            ("end.steps", end.steps, dec.steps),
            ("end.reached", end.reached, dec.reached),
            ("end.tick", end.tick, last),
        ):
            if got != want:
                self.say(m, end.tick, field, f"{got}, but the recorded Moves give {want}")
        if end.cost != dec.cost:
            self.say(
                m,
                end.tick,
                "end.cost",
                f"{end.cost!r}, but the recorded Moves on the attached true map cost "
                f"{dec.cost!r} (eq. acc_cost)",
            )

    def bits(self) -> None:
        cfg = self.cfg
        n_i = cfg.active_codebook.index_bits
        for i, t in enumerate(self.run.ticks):
            if t.abstraction is not None and t.received is not None:
                got, k = t.received, len(t.received.blocks)
                if got.bits != k * cfg.n_m + n_i:
                    self.say(
                        t.abstraction,
                        t.tick,
                        "n_theta",
                        f"{got.bits} bits, but k·n_m + n_i = {k}·{cfg.n_m} + {n_i}",
                    )
                if len(t.abstraction.data) != math.ceil(got.bits / 8):
                    self.say(
                        t.abstraction,
                        t.tick,
                        "payload",
                        f"{len(t.abstraction.data)} B, but θ = {got.theta} with {k} values is "
                        f"{got.bits} bits = {math.ceil(got.bits / 8)} B",
                    )
            if t.path is not None and t.path_value is not None:
                pos = self.dec.trail[i] if i < len(self.dec.trail) else None
                if pos is not None and t.path_value.start != pos:
                    self.say(
                        t.path,
                        t.tick,
                        "path.start",
                        f"{list(t.path_value.start)}, but the Seeker is at {list(pos)}",
                    )
                want = math.ceil(self.dec.link[i].path_bits / 8)
                if len(t.path.data) != want:
                    self.say(t.path, t.tick, "payload", f"{len(t.path.data)} B, not {want} B")

    def summary(self) -> None:
        s = self.rec.summary
        if s is None:
            return
        i = run_info(self.rec)
        ours: dict[str, str] = {
            "reached": str(i.reached),
            "steps": str(i.steps),
            "paper_bits": str(i.paper_bits),
            "payload_bytes": str(i.payload_bytes),
            "path_bits": str(i.path_bits),
            "path_bytes": str(i.path_bytes),
            "messages": str(i.abstractions),
            "fi_equivalent_bits": str(i.fi_bits),
        }
        if i.flies:  # the scout route's flies, counted apart from the map bandwidth
            ours |= {"flies": str(i.flies), "fly_bytes": str(i.fly_bytes)}
        for role, r in self.run.reports.items():
            ours |= {f"tcp.{role}.{k}": str(v) for k, v in r.tcp.items()}
        where = f"{self.rec.path}: metadata 'summary'"
        for k in sorted(set(s) - set(ours) - {"cost", *WRITER_ONLY}):
            self.out.append(Contradiction(where, _short(k)[1:-1], "a key no recorded figure has"))
        for k in WRITER_ONLY:
            if k in s and not s[k].isdigit():
                self.out.append(Contradiction(where, k, f"{_short(s[k])}, not a count"))
        for k, v in ours.items():
            if k not in s:
                self.out.append(Contradiction(where, k, f"missing (the recording gives {v})"))
            elif s[k] != v:
                self.out.append(
                    Contradiction(where, k, f"{_short(s[k])}, but the recording gives {v}")
                )
        try:
            cost = float(s.get("cost", "nan"))
        except ValueError:
            cost = math.nan
        if not abs(cost - i.cost) <= 1e-9 * max(1.0, i.cost):
            self.out.append(
                Contradiction(
                    where, "cost", f"{_short(s.get('cost'))}, but the recording gives {i.cost!r}"
                )
            )

    def reports(self) -> None:
        rec = self.rec
        mine = [m for m in rec.messages if m.index not in rec.faults]
        for role, r in sorted(self.run.reports.items()):
            m = self.run.once[f"report/{role}"]
            tcp = r.tcp
            if not tcp:
                continue  # `ss` was missing: nothing measured, nothing claimed
            unknown = sorted(set(tcp) - set(COUNTERS))
            missing = [k for k in COUNTERS if k not in tcp]
            for k in unknown:
                self.say(m, None, f"report.tcp[{_short(k)}]", "not a counter the kernel reports")
            if missing:
                self.say(m, None, "report.tcp", f"lacks {', '.join(missing)}")
            sent = sum(len(x.data) for x in mine if x.suffix in SENDS[role])
            got = sum(len(x.data) for x in mine if x.suffix in RECEIVES[role])
            for k, least in (("bytes_sent", sent), ("bytes_received", got)):
                if k in tcp and tcp[k] < least:
                    self.say(
                        m,
                        None,
                        f"report.tcp[{k!r}]",
                        f"{tcp[k]}, but the {role} {'sent' if k == 'bytes_sent' else 'received'} "
                        f"{least} B of recorded payloads",
                    )
            # the kernel's bytes_acked counts each connection's SYN (and FIN) as a byte
            slack = 2 * tcp.get("connections", 0)
            if "bytes_acked" in tcp and tcp["bytes_acked"] > tcp.get("bytes_sent", 0) + slack:
                self.say(
                    m,
                    None,
                    "report.tcp['bytes_acked']",
                    f"{tcp['bytes_acked']}, more than bytes_sent {tcp.get('bytes_sent', 0)} "
                    f"+ {slack} (a SYN and a FIN per connection)",
                )
            moved = tcp.get("bytes_sent", 0) + tcp.get("bytes_received", 0)
            if tcp.get("connections") == 0 and moved:
                self.say(m, None, "report.tcp['connections']", f"0, but {moved} B moved")


def contradictions(rec: Recording, run: Run) -> list[Contradiction]:
    """Every field of ``rec`` that the rest of it contradicts (module docstring); raises
    :class:`~tools.recording.model.RecordingError` where the Moves themselves are impossible."""
    c = _Checker(rec, run, decode_run(rec, run))
    c.scenario()
    c.senses()
    c.end()
    c.bits()
    c.reports()
    c.summary()
    return c.out
