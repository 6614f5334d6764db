"""Simulation-plane messages (msgpack): what the world and the robots say besides the bandwidth.

These are not robot-to-robot bandwidth and are not bit-packed; they are still validated on
decode exactly like the bit-packed ones (types, ranges, sizes), and every failure is a
``DecodeError``. Each payload is a msgpack map with a ``"t"`` field naming the message type.

=========  =====================  ===========================================================
type       direction              fields
=========  =====================  ===========================================================
hello      world → robot          v (protocol version), run (run id), role, config (RunConfig)
sense      world → robot          tick, pos [r, c], values (float64 list, the window row-major)
move       seeker → world         tick, move (0 UP, 1 DOWN, 2 LEFT, 3 RIGHT)
end        world → robots         tick, reached (bool), steps, cost
abort      any → all              reason (text)
report     robot → world          role, tcp (dict of OS byte counters, ints)
=========  =====================  ===========================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np

from .codebook import codebook_from_dict, codebook_to_dict
from .config import MODES, RunConfig
from .errors import CodebookError, DecodeError, EncodeError

PROTOCOL_VERSION = 1
MAX_SIM_MESSAGE_BYTES = 1 << 20
MAX_WINDOW_VALUES = 31 * 31
MAX_ROUTE = 1 << 16
MAX_MAP_SIDE = 1 << 15
MAX_TEXT = 1024
MAX_TICK = 1 << 31
ROLES = ("seeker", "supporter")
Cell = tuple[int, int]


@dataclass(frozen=True, slots=True)
class Hello:
    run_id: str
    role: str
    config: RunConfig
    version: int = PROTOCOL_VERSION


@dataclass(frozen=True, slots=True)
class Sense:
    tick: int
    pos: Cell
    values: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class Move:
    tick: int
    move: int


@dataclass(frozen=True, slots=True)
class End:
    tick: int
    reached: bool
    steps: int
    cost: float


@dataclass(frozen=True, slots=True)
class Abort:
    reason: str


@dataclass(frozen=True, slots=True)
class Report:
    role: str
    tcp: dict[str, int]


SimMessage = Hello | Sense | Move | End | Abort | Report


def _config_dict(c: RunConfig) -> dict[str, Any]:
    return {
        "shape": list(c.shape), "mode": c.mode, "seeker_start": list(c.seeker_start),
        "goal": list(c.goal), "seeker_window": c.seeker_window,
        "supporter_route": [list(p) for p in c.supporter_route],
        "supporter_window": c.supporter_window, "a": c.a, "epsilon": c.epsilon, "sigma": c.sigma,
        "n_m": c.n_m, "lambda0": c.lambda0, "codebook": codebook_to_dict(c.codebook),
    }


def encode(m: SimMessage) -> bytes:
    """Encode a simulation-plane message to msgpack bytes."""
    if isinstance(m, Hello):
        doc: dict[str, Any] = {"t": "hello", "v": m.version, "run": m.run_id, "role": m.role, "config": _config_dict(m.config)}
    elif isinstance(m, Sense):
        doc = {"t": "sense", "tick": m.tick, "pos": list(m.pos), "values": [float(v) for v in m.values]}
    elif isinstance(m, Move):
        doc = {"t": "move", "tick": m.tick, "move": m.move}
    elif isinstance(m, End):
        doc = {"t": "end", "tick": m.tick, "reached": m.reached, "steps": m.steps, "cost": float(m.cost)}
    elif isinstance(m, Abort):
        doc = {"t": "abort", "reason": m.reason[:MAX_TEXT]}
    elif isinstance(m, Report):
        doc = {"t": "report", "role": m.role, "tcp": {str(k): int(v) for k, v in m.tcp.items()}}
    else:
        raise EncodeError(f"not a simulation-plane message: {m!r}")
    return msgpack.packb(doc, use_bin_type=True)


# ---- decoding: every field checked, every failure a DecodeError -------------------------------


def _int(d: dict[str, Any], k: str, lo: int, hi: int) -> int:
    v = d.get(k)
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise DecodeError(f"field {k!r} must be an integer in [{lo}, {hi}], got {v!r}")
    return v


def _float(d: dict[str, Any], k: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    v = d.get(k)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not lo <= v <= hi:
        raise DecodeError(f"field {k!r} must be a finite number in [{lo}, {hi}], got {v!r}")
    return float(v)


def _str(d: dict[str, Any], k: str, choices: tuple[str, ...] | None = None) -> str:
    v = d.get(k)
    if not isinstance(v, str) or len(v) > MAX_TEXT or (choices is not None and v not in choices):
        want = f"one of {choices}" if choices else f"a string of at most {MAX_TEXT} characters"
        raise DecodeError(f"field {k!r} must be {want}, got {v!r:.80}")
    return v


def _cell(v: Any, k: str) -> Cell:
    if not (isinstance(v, list) and len(v) == 2 and all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i < MAX_MAP_SIDE for i in v)):
        raise DecodeError(f"field {k!r} must be [row, column] non-negative integers, got {v!r:.80}")
    return (v[0], v[1])


def _config(v: Any) -> RunConfig:
    if not isinstance(v, dict):
        raise DecodeError(f"hello.config must be a map, got {type(v).__name__}")
    shape = _cell(v.get("shape"), "config.shape")
    if min(shape) < 1:
        raise DecodeError(f"config.shape {shape} must be positive")
    route = v.get("supporter_route")
    if not isinstance(route, list) or len(route) > MAX_ROUTE:
        raise DecodeError(f"config.supporter_route must be a list of at most {MAX_ROUTE} cells")
    try:
        codebook = codebook_from_dict(v.get("codebook"), "hello.config.codebook")
    except CodebookError as exn:
        raise DecodeError(str(exn)) from exn
    cfg = RunConfig(
        shape=shape, mode=_str(v, "mode", MODES),
        seeker_start=_cell(v.get("seeker_start"), "config.seeker_start"), goal=_cell(v.get("goal"), "config.goal"),
        seeker_window=_int(v, "seeker_window", 1, 31),
        supporter_route=tuple(_cell(p, "config.supporter_route") for p in route),
        supporter_window=_int(v, "supporter_window", 1, 31), a=_float(v, "a", 0.0),
        epsilon=_float(v, "epsilon", 0.0, 1.0), sigma=_float(v, "sigma", 0.0),
        n_m=_int(v, "n_m", 1, 32), lambda0=_float(v, "lambda0", 0.0), codebook=codebook,
    )
    for c in (cfg.seeker_start, cfg.goal, *cfg.supporter_route):
        if c[0] >= shape[0] or c[1] >= shape[1]:
            raise DecodeError(f"config: cell {list(c)} is outside the {shape[0]}x{shape[1]} map")
    return cfg


def decode(data: bytes) -> SimMessage:
    """Decode and validate a simulation-plane message; raise ``DecodeError`` on anything else."""
    if len(data) > MAX_SIM_MESSAGE_BYTES:
        raise DecodeError(f"message of {len(data)} bytes exceeds MAX_SIM_MESSAGE_BYTES = {MAX_SIM_MESSAGE_BYTES}")
    try:
        d = msgpack.unpackb(
            data, raw=False, strict_map_key=True,
            max_str_len=MAX_SIM_MESSAGE_BYTES, max_array_len=MAX_ROUTE, max_map_len=64,
        )
    except Exception as exn:  # msgpack raises several unrelated exception types
        raise DecodeError(f"not a msgpack message: {exn}") from None
    if not isinstance(d, dict):
        raise DecodeError(f"a simulation message is a msgpack map, got {type(d).__name__}")
    kind = d.get("t")
    try:
        if kind == "hello":
            version = _int(d, "v", 0, 1 << 16)
            if version != PROTOCOL_VERSION:
                raise DecodeError(
                    f"protocol version {version} is not supported (this build speaks {PROTOCOL_VERSION}); "
                    "run the same commap version on every machine"
                )
            return Hello(_str(d, "run"), _str(d, "role", ROLES), _config(d.get("config")), version)
        if kind == "sense":
            values = d.get("values")
            if not isinstance(values, list) or len(values) > MAX_WINDOW_VALUES:
                raise DecodeError(f"sense.values must be a list of at most {MAX_WINDOW_VALUES} numbers")
            arr = np.array([v if isinstance(v, float | int) and not isinstance(v, bool) else np.nan for v in values], dtype=np.float64)
            if arr.size and (not np.isfinite(arr).all() or arr.min() < 0 or arr.max() > 1):
                raise DecodeError("sense.values must be numbers in [0, 1]")
            return Sense(_int(d, "tick", 0, MAX_TICK), _cell(d.get("pos"), "sense.pos"), tuple(float(v) for v in arr))
        if kind == "move":
            return Move(_int(d, "tick", 0, MAX_TICK), _int(d, "move", 0, 3))
        if kind == "end":
            reached = d.get("reached")
            if not isinstance(reached, bool):
                raise DecodeError(f"end.reached must be a boolean, got {reached!r}")
            return End(_int(d, "tick", 0, MAX_TICK), reached, _int(d, "steps", 0, MAX_TICK), _float(d, "cost", 0.0))
        if kind == "abort":
            return Abort(_str(d, "reason"))
        if kind == "report":
            tcp = d.get("tcp")
            if not isinstance(tcp, dict) or len(tcp) > 32 or not all(
                isinstance(k, str) and isinstance(v, int) and not isinstance(v, bool) and v >= 0 for k, v in tcp.items()
            ):
                raise DecodeError("report.tcp must map at most 32 names to non-negative integers")
            return Report(_str(d, "role", ROLES), dict(tcp))
    except (ValueError, TypeError) as exn:  # a constructor's own check (e.g. RunConfig)
        raise DecodeError(f"invalid {kind} message: {exn}") from None
    raise DecodeError(f"unknown message type {kind!r:.40}; expected hello, sense, move, end, abort or report")
