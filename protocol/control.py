"""Control-plane messages (msgpack): what the world and the robots say besides the bandwidth.

These are not robot-to-robot bandwidth and are not bit-packed; they are still validated exactly
like the bit-packed ones. Each message is a frozen dataclass that checks its fields on
construction (``EncodeError``); ``encode`` packs it as a msgpack map whose ``"t"`` field names
the type; ``decode`` checks the type of every field, rejects missing and unknown fields, checks
every range and size and raises ``DecodeError`` — never anything else — on any other input.

=========  =====================  ===========================================================
type       direction              fields
=========  =====================  ===========================================================
hello      world → robot          v (protocol version), run (run id), role, config (RunConfig)
sense      world → robot          tick, pos [r, c], values (float64 list, the window row-major)
move       seeker → world         tick, move (0 UP, 1 DOWN, 2 LEFT, 3 RIGHT)
fly        supporter → world      tick, pos [r, c] (the scout route's cell at tick; docs/protocol.md)
end        world → robots         tick, reached (bool), steps, cost
abort      any → all              reason (text)
report     robot → world          role, tcp (map of OS byte counters, ints)
=========  =====================  ===========================================================

The field types and limits are tabled in ``docs/protocol.md``.
"""

from __future__ import annotations

import math
import numbers
import operator
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import msgpack
import numpy as np

from .codebook import (
    CODEBOOK_FORMAT,
    MAX_TEMPLATES,
    MAX_WINDOW,
    Codebook,
    codebook_from_dict,
    codebook_to_dict,
)
from .config import MAX_RUN_CELLS, MAX_TEAM, METHODS, MODES, WALLS, RunConfig, SeekerSpec
from .errors import CodebookError, DecodeError, EncodeError
from .keys import check_run_id
from .messages import MAX_MAP_SIDE
from .quantize import MAX_VALUE_BITS, MIN_VALUE_BITS
from .scout import MAX_SPEED, ROUTES
from .window import window_cells

PROTOCOL_VERSION = 1
MAX_VERSION = 0xFFFF
MAX_SIM_MESSAGE_BYTES = 1 << 20
MAX_WINDOW_VALUES = MAX_WINDOW * MAX_WINDOW
MAX_ROUTE = 1 << 16
MAX_TEXT = 1024  # characters of a text field (an abort reason is cut to this length)
MAX_TICK = 1 << 31
MAX_COUNTERS = 32  # entries of report.tcp
MAX_COUNTER_NAME = 64
MAX_COUNTER = (1 << 64) - 1
MAX_MAP_FIELDS = 64  # entries of any msgpack map
MAX_CODEBOOK_CELLS = MAX_TEMPLATES * MAX_WINDOW * MAX_WINDOW
ROLES = ("seeker", "supporter")
# a robot's name: its role (a pair), or role/index in a team (protocol.keys.robot)
_NAME = re.compile(r"^(seeker|supporter)(/(0|[1-9][0-9]?))?$")


def check_name(name: Any, what: str) -> str:
    """``name`` if it names a robot: ``seeker``, ``supporter``, or ``<role>/<index>`` with an
    index below ``MAX_TEAM``; else ``EncodeError``."""
    m = _NAME.fullmatch(name) if isinstance(name, str) else None
    if m is None or (m.group(3) is not None and int(m.group(3)) >= MAX_TEAM):
        raise EncodeError(
            f"{what} = {name!r:.40} is not seeker, supporter or <role>/<index below {MAX_TEAM}>"
        )
    return name


Cell = tuple[int, int]

# ---- construction-time checks (our own misuse: EncodeError) --------------------------------


def _index(v: Any, what: str, lo: int, hi: int) -> int:
    if isinstance(v, bool | np.bool_):
        raise EncodeError(f"{what} must be an integer, got {v!r}")
    try:
        i = operator.index(v)
    except TypeError:
        raise EncodeError(f"{what} must be an integer, got {v!r:.80}") from None
    if not lo <= i <= hi:
        raise EncodeError(f"{what} = {i} is outside [{lo}, {hi}]")
    return i


def _real(v: Any, what: str, lo: float, hi: float = math.inf, *, open_lo: bool = False) -> float:
    if isinstance(v, bool | np.bool_) or not isinstance(v, numbers.Real):
        raise EncodeError(f"{what} must be a number, got {v!r:.80}")
    x = float(v)
    if not math.isfinite(x) or not (lo < x if open_lo else lo <= x) or not x <= hi:
        raise EncodeError(
            f"{what} = {x!r} must be finite and in {'(' if open_lo else '['}{lo}, {hi}]"
        )
    return x


def _cell(v: Any, what: str, shape: Cell = (MAX_MAP_SIDE, MAX_MAP_SIDE)) -> Cell:
    if isinstance(v, str | bytes) or not isinstance(v, Sequence | np.ndarray) or len(v) != 2:
        raise EncodeError(f"{what} must be (row, column), got {v!r:.80}")
    rows, cols = shape
    return (_index(v[0], f"{what} row", 0, rows - 1), _index(v[1], f"{what} column", 0, cols - 1))


def _window(v: Any, what: str) -> int:
    w = _index(v, what, 1, MAX_WINDOW)
    if w % 2 == 0:
        raise EncodeError(f"{what} = {w} must be odd (the robot sits at the centre)")
    return w


def check_config(c: RunConfig) -> None:
    """Raise ``EncodeError`` unless ``c`` can travel in a Hello (every range of the spec)."""
    if not isinstance(c, RunConfig):
        raise EncodeError(f"hello.config must be a RunConfig, got {type(c).__name__}")
    shape = _cell(c.shape, "config.shape", (MAX_MAP_SIDE + 1, MAX_MAP_SIDE + 1))
    if min(shape) < 1:
        raise EncodeError(f"config.shape {list(shape)} must have at least one row and one column")
    if shape[0] * shape[1] > MAX_RUN_CELLS:
        raise EncodeError(
            f"config.shape {list(shape)} has {shape[0] * shape[1]} cells, over MAX_RUN_CELLS = "
            f"{MAX_RUN_CELLS} (2048²): a robot would allocate gigabytes"
        )
    if c.mode not in MODES:
        raise EncodeError(f"config.mode = {c.mode!r} is not one of {', '.join(MODES)}")
    _cell(c.seeker_start, "config.seeker_start", shape)
    _cell(c.goal, "config.goal", shape)
    _window(c.seeker_window, "config.seeker_window")
    if len(c.supporter_route) > MAX_ROUTE:
        raise EncodeError(
            f"config.supporter_route has {len(c.supporter_route)} cells, over MAX_ROUTE = {MAX_ROUTE}"
        )
    for i, p in enumerate(c.supporter_route):
        _cell(p, f"config.supporter_route[{i}]", shape)
    w = _window(c.supporter_window, "config.supporter_window")
    if not isinstance(c.codebook, Codebook) or c.codebook.window != w:
        raise EncodeError(f"config.codebook must be a Codebook over the {w}x{w} supporter window")
    _real(c.a, "config.a", 0.0)
    _real(c.epsilon, "config.epsilon", 0.0, 1.0)
    _real(c.sigma, "config.sigma", 0.0, open_lo=True)
    _index(c.n_m, "config.n_m", MIN_VALUE_BITS, MAX_VALUE_BITS)
    _real(c.lambda0, "config.lambda0", 0.0)
    if c.walls not in WALLS:
        raise EncodeError(f"config.walls = {c.walls!r:.40} is not one of {', '.join(WALLS)}")
    if c.method not in METHODS:
        raise EncodeError(f"config.method = {c.method!r:.40} is not one of {', '.join(METHODS)}")
    if c.route not in ROUTES:
        raise EncodeError(f"config.route = {c.route!r:.40} is not one of {', '.join(ROUTES)}")
    _index(c.speed, "config.speed", 1, MAX_SPEED)
    if len(c.more_seekers) >= MAX_TEAM or len(c.more_routes) >= MAX_TEAM:
        raise EncodeError(
            f"config: a team has at most {MAX_TEAM} Seekers and {MAX_TEAM} Supporters"
        )
    for i, s in enumerate(c.more_seekers, 1):
        _cell(s.start, f"config.seekers[{i}].start", shape)
        _cell(s.goal, f"config.seekers[{i}].goal", shape)
        _window(s.window, f"config.seekers[{i}].window")
    for j, route in enumerate(c.more_routes, 1):
        if not 1 <= len(route) <= MAX_ROUTE:
            raise EncodeError(f"config.routes[{j}] has {len(route)} cells, not 1..{MAX_ROUTE}")
        for i, p in enumerate(route):
            _cell(p, f"config.routes[{j}][{i}]", shape)


# ---- the messages --------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Hello:
    run_id: str
    role: str
    config: RunConfig
    version: int = PROTOCOL_VERSION

    def __post_init__(self) -> None:
        try:
            check_run_id(self.run_id)
        except (ValueError, TypeError) as exn:
            raise EncodeError(f"hello.run: {exn}") from None
        if self.run_id.endswith("\n"):  # check_run_id's "$" lets one trailing newline through
            raise EncodeError(f"hello.run: run id {self.run_id!r} must not end with a newline")
        check_name(self.role, "hello.role")
        check_config(self.config)
        object.__setattr__(self, "version", _index(self.version, "hello.v", 0, MAX_VERSION))


@dataclass(frozen=True, slots=True)
class Sense:
    tick: int
    pos: Cell
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "tick", _index(self.tick, "sense.tick", 0, MAX_TICK))
        object.__setattr__(self, "pos", _cell(self.pos, "sense.pos"))
        if isinstance(self.values, str | bytes) or not isinstance(
            self.values, Sequence | np.ndarray
        ):
            raise EncodeError(
                f"sense.values must be a sequence of numbers, got {self.values!r:.80}"
            )
        if len(self.values) > MAX_WINDOW_VALUES:
            raise EncodeError(
                f"sense.values has {len(self.values)} values, over {MAX_WINDOW_VALUES}"
            )
        values = tuple(_real(v, f"sense.values[{j}]", 0.0, 1.0) for j, v in enumerate(self.values))
        object.__setattr__(self, "values", values)


@dataclass(frozen=True, slots=True)
class Move:
    tick: int
    move: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "tick", _index(self.tick, "move.tick", 0, MAX_TICK))
        object.__setattr__(self, "move", _index(self.move, "move.move", 0, 3))


@dataclass(frozen=True, slots=True)
class Fly:
    """The Supporter's cell at ``tick`` under the scout route, sent after its abstraction of
    ``tick - 1``: the world checks it against the motion model and senses there."""

    tick: int
    pos: Cell

    def __post_init__(self) -> None:
        object.__setattr__(self, "tick", _index(self.tick, "fly.tick", 1, MAX_TICK))
        object.__setattr__(self, "pos", _cell(self.pos, "fly.pos"))


@dataclass(frozen=True, slots=True)
class End:
    tick: int
    reached: bool
    steps: int
    cost: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "tick", _index(self.tick, "end.tick", 0, MAX_TICK))
        if not isinstance(self.reached, bool | np.bool_):
            raise EncodeError(f"end.reached must be a boolean, got {self.reached!r:.40}")
        object.__setattr__(self, "reached", bool(self.reached))
        object.__setattr__(self, "steps", _index(self.steps, "end.steps", 0, MAX_TICK))
        object.__setattr__(self, "cost", _real(self.cost, "end.cost", 0.0))


@dataclass(frozen=True, slots=True)
class Abort:
    """Why a run stops; a reason longer than ``MAX_TEXT`` characters is cut to that length."""

    reason: str

    def __post_init__(self) -> None:
        if not isinstance(self.reason, str):
            raise EncodeError(f"abort.reason must be text, got {type(self.reason).__name__}")
        object.__setattr__(self, "reason", self.reason[:MAX_TEXT])


@dataclass(frozen=True, slots=True)
class Report:
    role: str
    tcp: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_name(self.role, "report.role")
        if not isinstance(self.tcp, Mapping) or len(self.tcp) > MAX_COUNTERS:
            raise EncodeError(f"report.tcp must map at most {MAX_COUNTERS} names to counters")
        tcp = {}
        for k, v in self.tcp.items():
            if not isinstance(k, str) or not 1 <= len(k) <= MAX_COUNTER_NAME:
                raise EncodeError(
                    f"report.tcp name {k!r:.80} must be 1-{MAX_COUNTER_NAME} characters"
                )
            tcp[k] = _index(v, f"report.tcp[{k!r}]", 0, MAX_COUNTER)
        object.__setattr__(self, "tcp", tcp)


SimMessage = Hello | Sense | Move | Fly | End | Abort | Report


def _config_dict(c: RunConfig) -> dict[str, Any]:
    doc: dict[str, Any] = {
        "shape": [int(n) for n in c.shape],
        "mode": c.mode,
        "seeker_start": [int(i) for i in c.seeker_start],
        "goal": [int(i) for i in c.goal],
        "seeker_window": int(c.seeker_window),
        "supporter_route": [[int(i) for i in p] for p in c.supporter_route],
        "supporter_window": int(c.supporter_window),
        "a": float(c.a),
        "epsilon": float(c.epsilon),
        "sigma": float(c.sigma),
        "n_m": int(c.n_m),
        "lambda0": float(c.lambda0),
        "codebook": codebook_to_dict(c.codebook),
    }
    # optional, written only when not the default, so a default Hello keeps its bytes
    if c.walls != "measured":
        doc["walls"] = c.walls
    if c.method != "paper":
        doc["method"] = c.method
    if c.route != "fixed":
        doc["route"] = c.route
    if c.speed != 1:
        doc["speed"] = int(c.speed)
    if c.more_seekers:  # a team's robots 1.. (a pair's Hello keeps its bytes)
        doc["more_seekers"] = [
            {
                "start": [int(i) for i in s.start],
                "goal": [int(i) for i in s.goal],
                "window": s.window,
            }
            for s in c.more_seekers
        ]
    if c.more_routes:
        doc["more_routes"] = [[[int(i) for i in p] for p in r] for r in c.more_routes]
    return doc


def encode(m: SimMessage) -> bytes:
    """Encode a simulation-plane message to msgpack bytes (a map, keys in the order tabled)."""
    if isinstance(m, Hello):
        doc: dict[str, Any] = {
            "t": "hello",
            "v": m.version,
            "run": m.run_id,
            "role": m.role,
            "config": _config_dict(m.config),
        }
    elif isinstance(m, Sense):
        doc = {"t": "sense", "tick": m.tick, "pos": list(m.pos), "values": list(m.values)}
    elif isinstance(m, Move):
        doc = {"t": "move", "tick": m.tick, "move": m.move}
    elif isinstance(m, Fly):
        doc = {"t": "fly", "tick": m.tick, "pos": list(m.pos)}
    elif isinstance(m, End):
        doc = {"t": "end", "tick": m.tick, "reached": m.reached, "steps": m.steps, "cost": m.cost}
    elif isinstance(m, Abort):
        doc = {"t": "abort", "reason": m.reason}
    elif isinstance(m, Report):
        doc = {"t": "report", "role": m.role, "tcp": dict(m.tcp)}
    else:
        raise EncodeError(f"not a simulation-plane message: {m!r:.80}")
    try:
        return msgpack.packb(doc, use_bin_type=True)
    except (TypeError, ValueError, OverflowError) as exn:  # e.g. a lone surrogate in a str
        raise EncodeError(f"cannot pack {doc['t']} message: {exn}") from exn


# ---- decoding: every field's type checked here, its range by the constructor ----------------


def _fields(
    v: Any, what: str, required: tuple[str, ...], optional: tuple[str, ...] = ()
) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise DecodeError(f"{what} must be a msgpack map, got {type(v).__name__}")
    missing = [k for k in required if k not in v]
    extra = [k for k in v if k not in required and k not in optional]
    if missing or extra:
        raise DecodeError(
            f"{what}: missing fields {missing}, unknown fields {[str(k)[:40] for k in extra[:5]]}"
        )
    return v


def _int(v: Any, what: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise DecodeError(f"{what} must be an integer, got {v!r:.80}")
    return v


def _num(v: Any, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise DecodeError(f"{what} must be a number, got {v!r:.80}")
    if isinstance(v, int) and abs(v) > 1 << 53:
        raise DecodeError(f"{what} = {v} is too large for a float64")
    return float(v)


def _text(v: Any, what: str) -> str:
    if not isinstance(v, str) or len(v) > MAX_TEXT:
        raise DecodeError(f"{what} must be text of at most {MAX_TEXT} characters, got {v!r:.80}")
    return v


def _list(v: Any, what: str, lo: int, hi: int) -> list[Any]:
    if not isinstance(v, list) or not lo <= len(v) <= hi:
        raise DecodeError(f"{what} must be an array of {lo} to {hi} items, got {v!r:.80}")
    return v


def _pair(v: Any, what: str) -> Cell:
    a, b = _list(v, what, 2, 2)
    return (_int(a, f"{what}[0]"), _int(b, f"{what}[1]"))


def _codebook(v: Any) -> Codebook:
    doc = _fields(v, "config.codebook", ("format", "window", "templates"), ("description",))
    if doc["format"] != CODEBOOK_FORMAT:
        raise DecodeError(
            f'config.codebook.format must be "{CODEBOOK_FORMAT}", got {doc["format"]!r:.80}'
        )
    window = _int(doc["window"], "config.codebook.window")
    _text(doc.get("description", ""), "config.codebook.description")
    cells = 0
    for i, t in enumerate(_list(doc["templates"], "config.codebook.templates", 1, MAX_TEMPLATES)):
        where = f"config.codebook.templates[{i}]"
        t = _fields(t, where, ("name", "blocks"), ("description",))
        _text(t["name"], f"{where}.name")
        _text(t.get("description", ""), f"{where}.description")
        for j, b in enumerate(_list(t["blocks"], f"{where}.blocks", 0, MAX_WINDOW_VALUES)):
            for p in _list(b, f"{where}.blocks[{j}]", 1, MAX_WINDOW_VALUES):
                r, c = _pair(p, f"{where}.blocks[{j}] cell")
                if not (0 <= r < window and 0 <= c < window):
                    raise DecodeError(
                        f"{where}.blocks[{j}] cell {[r, c]} leaves the {window}x{window} window"
                    )
            cells += len(b)
            if cells > MAX_CODEBOOK_CELLS:
                raise DecodeError(f"config.codebook has more than {MAX_CODEBOOK_CELLS} cells")
    try:
        return codebook_from_dict(doc, "hello.config.codebook")
    except CodebookError as exn:
        raise DecodeError(str(exn)) from exn


_CONFIG_FIELDS = (
    "shape",
    "mode",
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
    "codebook",
)


def _config(v: Any) -> RunConfig:
    d = _fields(
        v,
        "hello.config",
        _CONFIG_FIELDS,
        ("walls", "method", "more_seekers", "more_routes", "route", "speed"),
    )
    more_seekers = []
    for i, s in enumerate(_list(d.get("more_seekers", []), "config.more_seekers", 0, MAX_TEAM - 1)):
        s = _fields(s, f"config.more_seekers[{i}]", ("start", "goal", "window"))
        where = f"config.more_seekers[{i}]"
        more_seekers.append(
            SeekerSpec(
                _pair(s["start"], f"{where}.start"),
                _pair(s["goal"], f"{where}.goal"),
                _int(s["window"], f"{where}.window"),
            )
        )
    more_routes = tuple(
        tuple(
            _pair(p, f"config.more_routes[{j}][{i}]")
            for i, p in enumerate(_list(r, f"config.more_routes[{j}]", 1, MAX_ROUTE))
        )
        for j, r in enumerate(
            _list(d.get("more_routes", []), "config.more_routes", 0, MAX_TEAM - 1)
        )
    )
    route_kind = _text(d.get("route", "fixed"), "config.route")
    if route_kind not in ROUTES:
        raise DecodeError(f"config.route = {route_kind!r:.40} is not one of {', '.join(ROUTES)}")
    speed = _int(d.get("speed", 1), "config.speed")
    if not 1 <= speed <= MAX_SPEED:
        raise DecodeError(f"config.speed = {speed} is outside [1, {MAX_SPEED}]")
    walls = _text(d.get("walls", "measured"), "config.walls")
    method = _text(d.get("method", "paper"), "config.method")
    if walls not in WALLS:
        raise DecodeError(f"config.walls = {walls!r:.40} is not one of {', '.join(WALLS)}")
    if method not in METHODS:
        raise DecodeError(f"config.method = {method!r:.40} is not one of {', '.join(METHODS)}")
    route = _list(d["supporter_route"], "config.supporter_route", 0, MAX_ROUTE)
    mode = _text(d["mode"], "config.mode")
    if mode not in MODES:
        raise DecodeError(f"config.mode = {mode!r:.40} is not one of {', '.join(MODES)}")
    return RunConfig(
        shape=_pair(d["shape"], "config.shape"),
        mode=mode,
        seeker_start=_pair(d["seeker_start"], "config.seeker_start"),
        goal=_pair(d["goal"], "config.goal"),
        seeker_window=_int(d["seeker_window"], "config.seeker_window"),
        supporter_route=tuple(
            _pair(p, f"config.supporter_route[{i}]") for i, p in enumerate(route)
        ),
        supporter_window=_int(d["supporter_window"], "config.supporter_window"),
        a=_num(d["a"], "config.a"),
        epsilon=_num(d["epsilon"], "config.epsilon"),
        sigma=_num(d["sigma"], "config.sigma"),
        n_m=_int(d["n_m"], "config.n_m"),
        lambda0=_num(d["lambda0"], "config.lambda0"),
        codebook=_codebook(d["codebook"]),
        walls=walls,
        method=method,
        route=route_kind,
        speed=speed,
        more_seekers=tuple(more_seekers),
        more_routes=more_routes,
    )


def _message(d: dict[str, Any]) -> SimMessage:
    kind = d.get("t")
    if kind == "hello":
        d = _fields(d, "hello", ("t", "v", "run", "role", "config"))
        version = _int(d["v"], "hello.v")
        if version != PROTOCOL_VERSION:
            raise DecodeError(
                f"protocol version {version} is not supported (this build speaks {PROTOCOL_VERSION}); "
                "run the same commap version on every machine"
            )
        return Hello(
            _text(d["run"], "hello.run"),
            _text(d["role"], "hello.role"),
            _config(d["config"]),
            version,
        )
    if kind == "sense":
        d = _fields(d, "sense", ("t", "tick", "pos", "values"))
        values = _list(d["values"], "sense.values", 0, MAX_WINDOW_VALUES)
        nums = tuple(_num(x, f"sense.values[{j}]") for j, x in enumerate(values))
        return Sense(_int(d["tick"], "sense.tick"), _pair(d["pos"], "sense.pos"), nums)
    if kind == "move":
        d = _fields(d, "move", ("t", "tick", "move"))
        return Move(_int(d["tick"], "move.tick"), _int(d["move"], "move.move"))
    if kind == "fly":
        d = _fields(d, "fly", ("t", "tick", "pos"))
        return Fly(_int(d["tick"], "fly.tick"), _pair(d["pos"], "fly.pos"))
    if kind == "end":
        d = _fields(d, "end", ("t", "tick", "reached", "steps", "cost"))
        if not isinstance(d["reached"], bool):
            raise DecodeError(f"end.reached must be a boolean, got {d['reached']!r:.40}")
        return End(
            _int(d["tick"], "end.tick"),
            d["reached"],
            _int(d["steps"], "end.steps"),
            _num(d["cost"], "end.cost"),
        )
    if kind == "abort":
        d = _fields(d, "abort", ("t", "reason"))
        return Abort(_text(d["reason"], "abort.reason"))
    if kind == "report":
        d = _fields(d, "report", ("t", "role", "tcp"))
        tcp = d["tcp"]
        if not isinstance(tcp, dict) or len(tcp) > MAX_COUNTERS:
            raise DecodeError(f"report.tcp must be a map of at most {MAX_COUNTERS} counters")
        counters = {
            _text(k, "report.tcp name"): _int(x, f"report.tcp[{k!r:.40}]") for k, x in tcp.items()
        }
        return Report(_text(d["role"], "report.role"), counters)
    raise DecodeError(
        f"unknown message type {kind!r:.40}; expected hello, sense, move, fly, end, abort or report"
    )


def check_sense(m: Sense, shape: Cell, window: int) -> Sense:
    """``m`` if it is a ``window``-wide view of a ``shape`` map: pos inside, one value per in-map cell."""
    if not (0 <= m.pos[0] < shape[0] and 0 <= m.pos[1] < shape[1]):
        raise DecodeError(f"sense.pos {list(m.pos)} is outside the {shape[0]}x{shape[1]} map")
    n = window_cells(m.pos, window, shape).size
    if len(m.values) != n:
        raise DecodeError(
            f"sense at {list(m.pos)} carries {len(m.values)} values; a {window}x{window} window "
            f"there has {n} in-map cells"
        )
    return m


def decode(data: bytes, *, shape: Cell | None = None, window: int | None = None) -> SimMessage:
    """Decode and validate a simulation-plane message; raise ``DecodeError`` on anything else.

    With ``shape`` and ``window`` (the receiver's map and window size) a Sense is also checked
    against them (:func:`check_sense`).
    """
    if not isinstance(data, bytes | bytearray | memoryview):
        raise DecodeError(f"a simulation message is bytes, got {type(data).__name__}")
    if len(data) > MAX_SIM_MESSAGE_BYTES:
        raise DecodeError(
            f"message of {len(data)} bytes exceeds MAX_SIM_MESSAGE_BYTES = {MAX_SIM_MESSAGE_BYTES}"
        )
    try:
        d = msgpack.unpackb(
            data,
            raw=False,
            strict_map_key=True,
            use_list=True,
            max_str_len=MAX_SIM_MESSAGE_BYTES,
            max_bin_len=0,
            max_ext_len=0,
            max_array_len=MAX_ROUTE,
            max_map_len=MAX_MAP_FIELDS,
        )
    except Exception as exn:  # msgpack raises several unrelated exception types
        raise DecodeError(f"not a msgpack message: {exn}") from None
    if not isinstance(d, dict):
        raise DecodeError(f"a simulation message is a msgpack map, got {type(d).__name__}")
    try:
        m = _message(d)
        if shape is not None and window is not None and isinstance(m, Sense):
            check_sense(m, shape, window)
        return m
    except DecodeError:
        raise
    except EncodeError as exn:  # a range the message's constructor checks
        raise DecodeError(f"invalid {d.get('t')!r:.20} message: {exn}") from exn
    except Exception as exn:  # a safety net: whatever the bytes, only DecodeError escapes
        raise DecodeError(f"invalid {d.get('t')!r:.20} message: {exn!r}") from exn
