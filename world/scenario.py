"""Scenarios: everything one run needs, from a TOML file or a built-in name.

Coordinates are ``(row, column)`` from the top-left cell ``(0, 0)``, as in an image. A scenario is
a frozen, validated dataclass; ``load_scenario`` reads TOML (see ``world/data/realistic.toml`` for
the annotated format) and every problem raises a :class:`ScenarioError` naming the field and the
fix. The map a scenario describes is built by :func:`world.mapsource.build_map`.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from protocol.codebook import DEFAULT_CODEBOOK
from protocol.config import DEFAULT_METHOD, MAX_TEAM, METHODS, WALLS, SeekerSpec
from protocol.scout import MAX_SPEED

from . import bounds
from .bounds import MAX_STEPS_LIMIT
from .errors import ScenarioError
from .routes import family_route, route_from_moves

Cell = tuple[int, int]
BUILTIN = ("realistic", "maze")  # the paper's two experiments (the map suite starts with them)
BUILTIN_TEAMS = ("team",)  # a team to run and watch: world/data/team.toml
VARY_CHOICES = ("none", "supporter_start", "seeker_endpoints", "scen")
# The keys of [map]; any other key is a generator option (see world/realistic.py, world/maps.maze).
MAP_KEYS = (
    "generator",
    "file",
    "size",
    "seed",
    "unknown",
    "crop",
    "crop_margin",
    "resample",
    "scen",
)
MAP_FILE_KEYS = ("file", "size", "unknown", "crop", "crop_margin", "resample", "scen")
"""The [map] keys that apply to a map file (the others are generator keys)."""
UNKNOWN_CHOICES = ("prior", "free", "occupied")
RESAMPLE_CHOICES = ("mean", "max")
MAP_GENERATOR_OPTIONS = ("loops", "min_room", "extra_doors", "clutter")  # maps.maze, realistic
# Every key a scenario may hold, by section ("" = the top level, beside the sections). A key not
# listed is an error that names it and the nearest valid one: adding a key is one line here.
KEYS: dict[str, tuple[str, ...]] = {
    "": ("name", "seed", "max_steps", "vary"),
    "map": (*MAP_KEYS, *MAP_GENERATOR_OPTIONS),
    "seeker": ("start", "goal", "window"),
    "supporter": ("start", "window", "t_max", "route", "speed"),
    "planner": ("a", "epsilon", "walls"),
    "encoder": ("sigma", "n_m", "codebook", "lambda0", "method"),
}
# sections that may also be arrays of tables, one per robot (a team: ``[[seeker]]``)
ROBOT_SECTIONS = ("seeker", "supporter")


@dataclass(frozen=True, slots=True)
class MapSpec:
    """Where the ground truth comes from: a generator (``realistic`` | ``maze``) or a file."""

    generator: str | None = None
    file: str | None = None
    # generator size, or the resample target of a file: an int sets the longer side
    size: tuple[int, int] | int | None = None
    seed: int = 0
    options: dict[str, Any] = field(default_factory=dict)
    unknown: str = "prior"  # what unknown cells of a file become: prior (0.5) | free | occupied
    crop: str | tuple[int, int, int, int] | None = None  # "known" or (r0, c0, r1, c1)
    crop_margin: int = 0  # with crop = "known": file cells kept around the known area
    resample: str = "mean"  # mean | max (a coarse cell as occupied as its most occupied part)
    scen: str | None = None  # a Moving AI .scen of start/goal pairs (vary = "scen")


@dataclass(frozen=True, slots=True)
class Scenario:
    """One run's parameters (paper symbols in comments)."""

    name: str
    map: MapSpec
    seeker_start: Cell  # p_A,0
    goal: Cell  # p_A,G
    seeker_window: int  # L_A
    supporter_route: tuple[Cell, ...]  # p_B,0 .. p_B,T_B,max-1
    supporter_window: int  # L_B
    # "fixed" flies supporter_route; "scout" chooses it online (protocol.scout): then the route
    # is its start held for T_B,max ticks (only the first cell and the length mean anything)
    route: str = "fixed"
    speed: int = 1  # the scout's motion model: at most this many 4-neighbour steps a tick
    a: float = 0.025
    epsilon: float = 0.501
    sigma: float = 10.0
    n_m: int = 12
    codebook: str = DEFAULT_CODEBOOK
    lambda0: float = 0.0  # λ(θ) = λ₀ n_θ
    method: str = DEFAULT_METHOD  # how the Supporter picks θ (protocol.config.METHODS)
    walls: str = "measured"  # how the Seeker prices measured walls (protocol.config.WALLS)
    max_steps: int = 1000
    seed: int = 0
    vary: str = "none"  # what an experiment varies between simulations
    source: str = "<memory>"
    # a team (docs/protocol.md, "Teams"): Seekers 1.. and the routes of Supporters 1..
    more_seekers: tuple[SeekerSpec, ...] = ()
    more_routes: tuple[tuple[Cell, ...], ...] = ()

    @property
    def t_max(self) -> int:
        """``T_B,max``: the ticks during which the Supporter (0) senses and sends."""
        return len(self.supporter_route)

    @property
    def seekers(self) -> tuple[SeekerSpec, ...]:
        """Every Seeker, by index (0 is the pair's)."""
        return (SeekerSpec(self.seeker_start, self.goal, self.seeker_window), *self.more_seekers)

    @property
    def routes(self) -> tuple[tuple[Cell, ...], ...]:
        """Every Supporter's route, by index (0 is the pair's)."""
        return (self.supporter_route, *self.more_routes)

    @property
    def team(self) -> bool:
        return bool(self.more_seekers or self.more_routes)

    def replace(self, **changes: Any) -> Scenario:
        return dataclasses.replace(self, **changes)

    def scouting(self) -> Scenario:
        """This scenario with the scout route: the same start, T_B,max and speed (the
        experiments' ``@scout``, on the same simulations as the fixed route)."""
        return self.replace(route="scout", supporter_route=(self.supporter_route[0],) * self.t_max)


def _cell(doc: dict[str, Any], key: str, where: str) -> Cell:
    v = doc.get(key)
    if not (isinstance(v, list) and len(v) == 2 and all(isinstance(i, int) for i in v)):
        raise ScenarioError(f"{where}.{key} must be [row, column] integers, got {_excerpt(v)}")
    return (v[0], v[1])


def _get(
    doc: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str, default: Any = ...
) -> Any:
    if key not in doc:
        if default is ...:
            raise ScenarioError(f"{where}.{key} is missing; add it to the scenario")
        return default
    v = doc[key]
    if isinstance(v, bool) or not isinstance(v, kind):
        raise ScenarioError(f"{where}.{key} must be {_kind(kind)}, got {_excerpt(v)}")
    bounds.check(f"{where}.{key}", v)  # the key's range (world/bounds.py: RANGES)
    return v


def _kind(kind: type | tuple[type, ...]) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    names = {int: "an integer", float: "a number", str: "text"}
    return " or ".join(dict.fromkeys(names.get(k, k.__name__) for k in kinds))


def _excerpt(v: Any, limit: int = 40) -> str:
    """``repr(v)`` cut to ``limit`` characters: an error line quotes a short excerpt."""
    text = repr(v)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _near(word: str, valid: list[str]) -> str:
    near = difflib.get_close_matches(word, valid, n=1, cutoff=0.6)
    return f": did you mean {near[0]}?" if near else f"; valid: {', '.join(valid)}"


def check_keys(doc: dict[str, Any]) -> None:
    """Unknown sections and keys, and numbers that are NaN or infinite, are errors (:data:`KEYS`)."""
    sections = [k for k in KEYS if k]
    for key, value in doc.items():
        if key in ROBOT_SECTIONS and isinstance(value, list):
            if not 1 <= len(value) <= MAX_TEAM or not all(isinstance(v, dict) for v in value):
                raise ScenarioError(
                    f"[[{key}]] must be 1 to {MAX_TEAM} tables, one per robot; got {len(value)} items"
                )
            for i, table in enumerate(value):
                for k, v in table.items():
                    if k not in KEYS[key]:
                        raise ScenarioError(
                            f"unknown key {key}[{i}].{k}{_near(k, list(KEYS[key]))}"
                        )
                    _finite(v, f"{key}[{i}].{k}")
        elif isinstance(value, dict):
            if key not in KEYS or not key:
                raise ScenarioError(f"unknown section [{key}]{_near(key, sections)}")
            for k, v in value.items():
                if k not in KEYS[key]:
                    raise ScenarioError(f"unknown key {key}.{k}{_near(k, list(KEYS[key]))}")
                _finite(v, f"{key}.{k}")
        elif key not in KEYS[""]:
            raise ScenarioError(f"unknown key {key}{_near(key, [*KEYS[''], *sections])}")
        else:
            _finite(value, key)


def _finite(v: Any, where: str) -> None:
    values = v if isinstance(v, list) else [v]
    for x in values:
        if isinstance(x, float) and not math.isfinite(x):
            raise ScenarioError(f"{where} = {x} must be a finite number")


def scenario_from_dict(
    doc: dict[str, Any], source: str = "<dict>", base: Path | None = None
) -> Scenario:
    """Build and validate a scenario from its TOML document (paths relative to ``base``)."""
    try:
        check_keys(doc)
        m = doc.get("map", {})
        seekers = _robots(doc, "seeker")
        supporters = _robots(doc, "supporter")
        sk, sp = seekers[0], supporters[0]
        pl = doc.get("planner", {})
        en = doc.get("encoder", {})
        mapspec = _mapspec(m, base, doc.get("seed", 0))
        start_b = _cell(sp, "start", "supporter")
        t_max = _get(sp, "t_max", int, "supporter", None)
        route_spec = sp.get("route", "family")
        scen = Scenario(
            name=_get(doc, "name", str, "scenario", Path(source).stem),
            map=mapspec,
            seeker_start=_cell(sk, "start", "seeker"),
            goal=_cell(sk, "goal", "seeker"),
            seeker_window=_get(sk, "window", int, "seeker"),
            supporter_route=tuple((start_b,)),  # completed below once the map shape is known
            supporter_window=_get(sp, "window", int, "supporter"),
            speed=_get(sp, "speed", int, "supporter", 1),
            a=float(_get(pl, "a", (int, float), "planner", 0.025)),
            epsilon=float(_get(pl, "epsilon", (int, float), "planner", 0.501)),
            sigma=float(_get(en, "sigma", (int, float), "encoder", 10.0)),
            n_m=_get(en, "n_m", int, "encoder", 12),
            codebook=_get(en, "codebook", str, "encoder", DEFAULT_CODEBOOK),
            lambda0=float(_get(en, "lambda0", (int, float), "encoder", 0.0)),
            method=_get(en, "method", str, "encoder", DEFAULT_METHOD),
            walls=_get(pl, "walls", str, "planner", "measured"),
            max_steps=_get(doc, "max_steps", int, "scenario", 1000),
            seed=_get(doc, "seed", int, "scenario", 0),
            vary=_get(doc, "vary", str, "scenario", "none"),
            source=source,
        )
    except ScenarioError as exn:
        raise ScenarioError(f"{source}: {exn}") from None
    if (
        scen.codebook != DEFAULT_CODEBOOK
        and base is not None
        and not Path(scen.codebook).is_absolute()
    ):
        scen = scen.replace(codebook=str(base / scen.codebook))
    scen = _with_route(scen, route_spec, t_max)
    if len(seekers) == 1 and len(supporters) == 1:
        return scen
    return _team(scen, seekers, supporters)


def _robots(doc: dict[str, Any], role: str) -> list[dict[str, Any]]:
    """The tables of every robot of ``role``: ``[role]`` is one, ``[[role]]`` one per robot."""
    v = doc.get(role, {})
    return v if isinstance(v, list) else [v]


def _team(
    scen: Scenario, seekers: list[dict[str, Any]], supporters: list[dict[str, Any]]
) -> Scenario:
    """``scen`` (robot 0 of each role, parsed) with Seekers and Supporters 1.. added. Every
    Supporter shares robot 0's window: the codebook is over that window."""
    more = []
    try:
        for i, sk in enumerate(seekers[1:], 1):
            where = f"seeker[{i}]"
            more.append(
                SeekerSpec(
                    _cell(sk, "start", where),
                    _cell(sk, "goal", where),
                    _get(sk, "window", int, where, scen.seeker_window),
                )
            )
        routes = []
        for j, sp in enumerate(supporters[1:], 1):
            where = f"supporter[{j}]"
            w = _get(sp, "window", int, where, scen.supporter_window)
            if w != scen.supporter_window:
                raise ScenarioError(
                    f"{where}.window = {w} but supporter[0].window = {scen.supporter_window}; "
                    "every Supporter senses the codebook's window: make them equal"
                )
            one = _with_route(
                scen.replace(supporter_route=(_cell(sp, "start", where),)),
                sp.get("route", "family"),
                _get(sp, "t_max", int, where, None),
            )
            if one.route != scen.route:
                raise ScenarioError(
                    f'{where}.route: every Supporter of a team flies a fixed route ("scout" is '
                    "for a pair)"
                )
            routes.append(one.supporter_route)
    except ScenarioError as exn:
        raise ScenarioError(f"{scen.source}: {exn}") from None
    return scen.replace(more_seekers=tuple(more), more_routes=tuple(routes))


def _mapspec(m: dict[str, Any], base: Path | None, seed: Any) -> MapSpec:
    """The [map] table as a MapSpec (file paths made relative to ``base``)."""
    size = m.get("size")
    is_int = isinstance(size, int) and not isinstance(size, bool)
    if size is not None and not (
        is_int
        or (isinstance(size, list) and len(size) == 2 and all(isinstance(v, int) for v in size))
    ):
        raise ScenarioError(f"map.size must be an integer or [rows, columns], got {_excerpt(size)}")
    if is_int and "file" not in m:
        size = [size, size]  # a generator's int size is a square
    paths = {}
    for key in ("file", "scen"):
        value = _get(m, key, str, "map", None)
        if value is not None and base is not None and not Path(value).is_absolute():
            value = str(base / value)
        paths[key] = value
    crop = m.get("crop")
    if crop is not None and crop != "known":
        if not (
            isinstance(crop, list) and len(crop) == 4 and all(isinstance(v, int) for v in crop)
        ):
            raise ScenarioError(
                f'map.crop must be "known" or [r0, c0, r1, c1], got {_excerpt(crop)}'
            )
        crop = tuple(crop)
    unknown = _get(m, "unknown", str, "map", "prior")
    if unknown not in UNKNOWN_CHOICES:
        raise ScenarioError(
            f"map.unknown = {_excerpt(unknown)}; choose one of {', '.join(UNKNOWN_CHOICES)}"
        )
    resample = _get(m, "resample", str, "map", "mean")
    if resample not in RESAMPLE_CHOICES:
        raise ScenarioError(
            f"map.resample = {_excerpt(resample)}; choose one of {', '.join(RESAMPLE_CHOICES)}"
        )
    margin = _get(m, "crop_margin", int, "map", 0)
    if margin < 0:
        raise ScenarioError(f"map.crop_margin = {margin} must be >= 0")
    if "generator" in m:
        extra = [k for k in MAP_FILE_KEYS if k in m and k not in ("file", "size")]
        if extra:
            raise ScenarioError(f"map: {', '.join(extra)} only apply to map.file")
    return MapSpec(
        generator=m.get("generator"),
        file=paths["file"],
        size=size if is_int and "file" in m else (tuple(size) if size is not None else None),
        seed=_get(m, "seed", int, "map", seed),
        options={k: v for k, v in m.items() if k not in MAP_KEYS},
        unknown=unknown,
        crop=crop,
        crop_margin=margin,
        resample=resample,
        scen=paths["scen"],
    )


def _with_route(scen: Scenario, route_spec: Any, t_max: int | None) -> Scenario:
    """Expand ``supporter.route`` ("family" or a move string) into cells."""
    start = scen.supporter_route[0]
    if not isinstance(route_spec, str):
        raise ScenarioError(
            f'{scen.source}: supporter.route must be "family", "scout" or a U/D/L/R string'
        )
    if route_spec == "scout":
        if t_max is None:
            raise ScenarioError(f'{scen.source}: supporter.t_max is required with route = "scout"')
        return scen.replace(route="scout", supporter_route=(start,) * max(t_max, 0))
    if route_spec == "family":
        if t_max is None:
            raise ScenarioError(f'{scen.source}: supporter.t_max is required with route = "family"')
        from .mapsource import map_shape  # the family route needs the map's size

        try:
            shape = map_shape(scen.map)
        except ScenarioError as exn:  # MapError too: the map is built here first
            raise ScenarioError(f"{scen.source}: {exn}") from None
        route = family_route(start, shape, t_max)
    else:
        if len(route_spec) > bounds.MAX_ROUTE:  # before a cell is made of it
            raise ScenarioError(
                f"{scen.source}: supporter.route has {len(route_spec)} moves, over the "
                f"{bounds.MAX_ROUTE} a Hello carries; shorten it"
            )
        route = route_from_moves(start, route_spec)
        if t_max is not None:
            if t_max > len(route):
                raise ScenarioError(
                    f"{scen.source}: supporter.t_max = {t_max} but the route has only "
                    f"{len(route)} cells; lengthen supporter.route or lower t_max"
                )
            route = route[:t_max]
    return scen.replace(supporter_route=tuple(route))


def _check_scout(scen: Scenario) -> None:
    """The scout route's fields: its kind, its speed, a start held T_B,max times, a pair."""
    src = scen.source
    if scen.route not in ("fixed", "scout"):
        raise ScenarioError(f'{src}: supporter.route = {scen.route!r}; "scout" or a fixed route')
    if not 1 <= scen.speed <= MAX_SPEED:
        raise ScenarioError(
            f"{src}: supporter.speed = {scen.speed} must be in [1, {MAX_SPEED}] cells per tick"
        )
    if scen.route == "fixed" and scen.speed != 1:
        raise ScenarioError(
            f'{src}: supporter.speed = {scen.speed} applies to route = "scout"; a fixed route '
            'moves one cell per tick: drop speed or set route = "scout"'
        )
    if scen.route == "scout" and scen.team:
        raise ScenarioError(
            f'{src}: route = "scout" is for one Seeker and one Supporter; a team flies fixed '
            "routes (docs/decisions.md, the scout route: how it extends to teams)"
        )
    if scen.route == "scout" and len(set(scen.supporter_route)) > 1:
        raise ScenarioError(
            f"{src}: a scout route is its start held T_B,max times (Scenario.scouting)"
        )


def validate(scen: Scenario, shape: tuple[int, int]) -> None:
    """Check a scenario against its map's ``shape``; raise ``ScenarioError`` naming the field."""
    src = scen.source

    def inside(c: Cell, what: str) -> None:
        if not (0 <= c[0] < shape[0] and 0 <= c[1] < shape[1]):
            raise ScenarioError(
                f"{src}: {what} {list(c)} is outside the {shape[0]}x{shape[1]} map; "
                f"rows must be in [0, {shape[0] - 1}] and columns in [0, {shape[1] - 1}]"
            )

    seeker = ["seeker"] if not scen.team else [f"seeker[{i}]" for i in range(len(scen.seekers))]
    supporter = (
        ["supporter"] if not scen.team else [f"supporter[{j}]" for j in range(len(scen.routes))]
    )
    for name, sk in zip(seeker, scen.seekers, strict=True):
        inside(sk.start, f"{name}.start")
        inside(sk.goal, f"{name}.goal")
    _check_scout(scen)
    fixed = scen.route == "fixed"
    for name, route in zip(supporter, scen.routes, strict=True):
        for i, c in enumerate(route):
            inside(c, f"{name} route cell {i}")
            if fixed and i and abs(c[0] - route[i - 1][0]) + abs(c[1] - route[i - 1][1]) != 1:
                raise ScenarioError(
                    f"{src}: {name} route step {i} goes from {list(route[i - 1])} to "
                    f"{list(c)}, which is not a neighbouring cell; the Supporter moves one cell "
                    "per tick"
                )
    windows = [(f"{n}.window", sk.window) for n, sk in zip(seeker, scen.seekers, strict=True)]
    for key, w in (
        *windows,
        ("supporter.window", scen.supporter_window),
    ):
        if w < 3 or w % 2 == 0 or w > min(shape):
            raise ScenarioError(
                f"{src}: {key} = {w}; a window must be odd, at least 3 (the Seeker must see its "
                f"neighbours) and at most the map's side {min(shape)}"
            )
    if not scen.a > 0.0:
        raise ScenarioError(f"{src}: planner.a = {scen.a} must be > 0 (a move always costs time)")
    if not scen.a > (least := bounds.min_a(shape[0] * shape[1], scen.epsilon)):
        raise ScenarioError(
            f"{src}: planner.a = {scen.a:g} must be > {least:.3g} on a {shape[0]}x{shape[1]} map: "
            "below it the planner's tie tolerance swallows a move's cost (world/bounds.py)"
        )
    if not 0.0 <= scen.epsilon <= 1.0:
        raise ScenarioError(f"{src}: planner.epsilon = {scen.epsilon} must be in [0, 1]")
    if not scen.sigma > 0.0:
        raise ScenarioError(f"{src}: encoder.sigma = {scen.sigma} must be > 0")
    if not 1 <= scen.n_m <= 32:
        raise ScenarioError(f"{src}: encoder.n_m = {scen.n_m} must be in [1, 32] bits")
    if scen.lambda0 < 0:
        raise ScenarioError(f"{src}: encoder.lambda0 = {scen.lambda0} must be >= 0")
    if scen.method not in METHODS:
        raise ScenarioError(
            f"{src}: encoder.method = {scen.method!r}; choose one of {', '.join(METHODS)}"
        )
    if scen.walls not in WALLS:
        raise ScenarioError(
            f"{src}: planner.walls = {scen.walls!r}; choose one of {', '.join(WALLS)}"
        )
    if not 1 <= scen.max_steps <= MAX_STEPS_LIMIT:
        raise ScenarioError(
            f"{src}: max_steps = {scen.max_steps} must be in [1, {MAX_STEPS_LIMIT}]"
        )
    if scen.vary not in VARY_CHOICES:
        raise ScenarioError(f"{src}: vary = {scen.vary!r}; choose one of {', '.join(VARY_CHOICES)}")
    if (scen.vary == "scen") != (scen.map.scen is not None):
        raise ScenarioError(
            f'{src}: vary = "scen" and map.scen (a Moving AI .scen file) go together'
        )
    for name, route in zip(supporter, scen.routes, strict=True):
        if not route:
            raise ScenarioError(f"{src}: the {name} route is empty; set {name}.t_max >= 1")
        if len(route) > bounds.MAX_ROUTE:
            raise ScenarioError(
                f"{src}: the {name} route has {len(route)} cells, over the "
                f"{bounds.MAX_ROUTE} a Hello carries; shorten {name}.route"
            )
    if len(scen.name) > bounds.MAX_NAME:
        raise ScenarioError(f"{src}: name is {len(scen.name)} characters, over {bounds.MAX_NAME}")


def load_scenario(source: str | Path) -> Scenario:
    """A built-in scenario by name (``realistic``, ``maze``) or a TOML file."""
    if str(source) in (*BUILTIN, *BUILTIN_TEAMS):
        text = resources.files("world").joinpath(f"data/{source}.toml").read_text()
        return scenario_from_dict(tomllib.loads(text), str(source))
    path = Path(source)
    try:
        found = path.is_file()
    except OSError as exn:
        raise ScenarioError(
            f"scenario {str(source)[:80]!r}: not a usable path ({exn.strerror})"
        ) from None
    if not found:
        raise ScenarioError(
            f"scenario {str(source)!r} is neither a built-in ({', '.join((*BUILTIN, *BUILTIN_TEAMS))}) "
            "nor a file"
        )
    try:
        doc = tomllib.loads(read_text(path, bounds.MAX_SCENARIO_BYTES, "a scenario"))
    except tomllib.TOMLDecodeError as exn:
        raise ScenarioError(f"{path}: not valid TOML ({exn}); fix the file") from exn
    except RecursionError:  # nesting deeper than the parser's stack (tomllib recurses)
        raise ScenarioError(f"{path}: not valid TOML (nested too deeply); fix the file") from None
    return scenario_from_dict(doc, str(path), base=path.parent)


def read_text(path: Path, limit: int, what: str) -> str:
    """The UTF-8 text of ``path``, read only if it is at most ``limit`` bytes (a device such as
    /dev/zero, or a file that is far too large for ``what``, is refused before it is read)."""
    try:
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exn:
        raise ScenarioError(
            f"{path}: cannot read it ({exn.strerror or exn}); check the path"
        ) from None
    if len(data) > limit:
        raise ScenarioError(f"{path}: over {limit} bytes, too large for {what}; check the path")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exn:
        raise ScenarioError(
            f"{path}: not UTF-8 text (byte {exn.start} is {data[exn.start]:#04x}); save it as UTF-8"
        ) from None
