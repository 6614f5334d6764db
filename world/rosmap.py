"""ROS map_server maps: the YAML (PyYAML) and its image (Pillow), read as map_server reads them.

:func:`read_ros_map` returns the occupancy grid with ``NaN`` where map_server would write -1
(unknown); :func:`world.maps.apply_unknown` then turns those cells into what the scenario asks
for. Row 0 is the image's top row.

What map_server does, and so do we (ROS 1 ``map_server/image_loader.cpp`` and ROS 2
``nav2_map_server/map_io.cpp`` agree unless said otherwise):

* The YAML is any YAML a YAML library reads: flow or block sequences, comments, quoting, extra
  keys (ignored, as map_server ignores them). ``image`` is required; a relative path is relative
  to the YAML's folder. Missing ``negate``/``occupied_thresh``/``free_thresh``/``mode`` take the
  values ROS 1 map_saver writes (0, 0.65, 0.196, trinary); ``resolution`` and ``origin``
  (``[x, y, yaw]``) are validated when given; they place the map in the world, not in our grid.
  ``negate`` may be 0/1 or false/true.
* The image is anything Pillow reads (PGM P2/P5 with comments and trailing bytes, PNG, BMP, ...).
  A pixel's shade is the mean of its colour channels in [0, 1] (in ``trinary`` mode the alpha
  channel is averaged in too, as both map_servers do); ``occ = 1 - shade`` (``shade`` if negate).
  A PGM whose maxval is not 255 is rescaled to 0..255 first, as SDL_image and Pillow do.
* ``trinary``: 1.0 if ``occ > occupied_thresh``, 0.0 if ``occ < free_thresh``, else unknown.
* ``scale``: the same 1.0/0.0, unknown where the pixel is not fully opaque (nav2's rule; a PGM
  has no alpha, so it has no unknown cells: its 205 grey is a near-free ramp value, exactly as
  map_server makes it), else the ramp ``(occ - free) / (occupied - free)`` (map_server rounds it
  to a percent; we keep the ratio).
* ``raw``: the pixel value ``v = round(255 * shade)`` is an occupancy percent: 0..100 gives
  ``v / 100``, anything else is unknown (nav2; ``negate`` is ignored, as in nav2).

Bounds: the YAML is at most :data:`MAX_YAML_BYTES`, holds no alias (so no ``<<`` merge) and
nests at most :data:`MAX_YAML_DEPTH` levels (checked on the parser's events, before anything is
built: expansion stays linear in the file's size), the image file at most
:data:`world.mapfiles.MAX_FILE_BYTES`, and an image whose header announces more than
:data:`world.mapfiles.MAX_MAP_CELLS` pixels is refused before its pixels are decoded.
"""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml
from PIL import Image, UnidentifiedImageError

from world.errors import MapError

Grid = npt.NDArray[np.float64]

MAX_YAML_BYTES = 1 << 20
"""Largest map_server YAML read (a real one is a few hundred bytes)."""
MAX_YAML_DEPTH = 8
"""Deepest nesting of sequences and mappings accepted (map_server's deepest is 2: ``origin``)."""
MODES = ("trinary", "scale", "raw")
DEFAULTS: dict[str, Any] = {"negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196}


def _excerpt(v: object, limit: int = 40) -> str:
    text = repr(v)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _number(where: str, key: str, value: object) -> float:
    """A finite number from YAML ``key`` (YAML ints and floats; not bools, strings or nan)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise MapError(f"{where}: '{key}' must be a finite number, got {_excerpt(value)}; fix it")
    return float(value)


def _line(event: yaml.Event) -> str:
    mark = event.start_mark
    return f" line {mark.line + 1}:" if mark is not None else ""


def _bounded(where: str, text: str) -> None:
    """Refuse, from the parser's events and before anything is built, YAML whose expansion is
    not bounded by its size: an alias (``*a``, and so a ``<<`` merge; nested aliases grow a
    543-byte file to gigabytes) or nesting deeper than :data:`MAX_YAML_DEPTH` (which the
    recursive composer would meet with ``RecursionError``). A map_server YAML needs neither."""
    depth = 0
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(event, yaml.AliasEvent):
            raise MapError(
                f"{where}:{_line(event)} a YAML alias (*{str(event.anchor)[:20]}); "
                "a map_server YAML needs none: write the value out"
            )
        if isinstance(event, yaml.SequenceStartEvent | yaml.MappingStartEvent):
            depth += 1
            if depth > MAX_YAML_DEPTH:
                raise MapError(
                    f"{where}:{_line(event)} nested deeper than "
                    f"{MAX_YAML_DEPTH} levels; a map_server YAML is a flat mapping"
                )
        elif isinstance(event, yaml.SequenceEndEvent | yaml.MappingEndEvent):
            depth -= 1


def read_yaml(yaml_path: Path) -> dict[str, Any]:
    """The map_server YAML as a dict, validated; ``image`` resolved against the YAML's folder."""
    from world.mapfiles import read_bytes

    where = str(yaml_path)
    raw = read_bytes(yaml_path, MAX_YAML_BYTES)
    try:
        text = raw.decode("utf-8")
        _bounded(where, text)
        doc = yaml.safe_load(text)
    except UnicodeDecodeError as exn:
        raise MapError(f"{where}: not UTF-8 text ({exn}); a map_server YAML is plain text") from exn
    except yaml.YAMLError as exn:
        mark = getattr(exn, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exn, "problem", None) or str(exn).splitlines()[0]
        raise MapError(f"{where}: not valid YAML{at} ({problem}); fix the file") from None
    if not isinstance(doc, dict):
        raise MapError(f"{where}: a map_server YAML is a mapping of keys, got {type(doc).__name__}")
    image = doc.get("image")
    if not isinstance(image, str) or not image:
        raise MapError(f"{where}: required key 'image' is missing or empty; add 'image: map.pgm'")
    if "resolution" in doc and not _number(where, "resolution", doc["resolution"]) > 0:
        raise MapError(f"{where}: 'resolution' must be > 0, got {doc['resolution']}; fix the YAML")
    if "origin" in doc:
        origin = doc["origin"]
        if not (isinstance(origin, list) and len(origin) == 3):
            raise MapError(f"{where}: 'origin' must be [x, y, yaw], got {_excerpt(origin)}; fix it")
        for v in origin:
            _number(where, "origin", v)
    fields = {**DEFAULTS, **{k: doc[k] for k in DEFAULTS if k in doc}}
    negate = fields["negate"]
    if negate not in (0, 1) or isinstance(negate, float):
        raise MapError(f"{where}: 'negate' must be 0 or 1, got {_excerpt(negate)}; fix the YAML")
    occ = _number(where, "occupied_thresh", fields["occupied_thresh"])
    free = _number(where, "free_thresh", fields["free_thresh"])
    for key, val in (("occupied_thresh", occ), ("free_thresh", free)):
        if not 0.0 <= val <= 1.0:
            raise MapError(f"{where}: '{key}' must be in [0, 1], got {val}; fix the YAML")
    if not free < occ:
        raise MapError(
            f"{where}: 'free_thresh' ({free}) must be less than 'occupied_thresh' ({occ}); "
            "fix the YAML"
        )
    mode = doc.get("mode", "trinary")
    if mode not in MODES:
        raise MapError(
            f"{where}: 'mode' must be one of {', '.join(MODES)}, got {_excerpt(mode)}; fix it"
        )
    path = Path(image) if Path(image).is_absolute() else yaml_path.parent / image
    return {"image": path, "negate": bool(negate), "occ": occ, "free": free, "mode": mode}


def read_image(path: Path) -> tuple[Grid, Grid | None, int]:
    """``(mean of the colour channels, alpha or None, number of colour channels)``, values in
    [0, 1], shape (rows, cols).

    The header is read first: more than MAX_MAP_CELLS pixels is refused before decoding."""
    from world.mapfiles import MAX_FILE_BYTES, check_cells, require_file

    where = str(path)
    require_file(path)
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise MapError(
            f"{where}: file is {size} bytes, over MAX_FILE_BYTES = {MAX_FILE_BYTES}; "
            "use a smaller map"
        )
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            im = Image.open(path)
        with im:
            cols, rows = im.size
            check_cells(where, rows, cols)
            im.load()
            return _channels(where, im)
    except MapError:
        raise
    except (UnidentifiedImageError, Image.DecompressionBombError) as exn:
        raise MapError(
            f"{where}: not an image Pillow can read ({exn}); use PGM, PNG or BMP"
        ) from None
    except (OSError, ValueError, SyntaxError) as exn:
        problem = str(exn)
        if "truncated" in problem or "not enough image data" in problem:
            problem = f"pixel data is truncated ({problem})"
        raise MapError(
            f"{where}: cannot decode the image: {problem}; re-export the image"
        ) from None


def _channels(where: str, im: Image.Image) -> tuple[Grid, Grid | None, int]:
    """Split a loaded Pillow image into (mean colour shade, alpha) in [0, 1]."""
    if im.mode in ("I", "I;16", "I;16B", "I;16L"):
        arr = np.asarray(im).astype(np.float64)
        return np.clip(arr / 65535.0, 0.0, 1.0), None, 1
    if im.mode == "F":
        raise MapError(f"{where}: floating-point images are not map images; save 8- or 16-bit")
    if im.mode == "1":
        im = im.convert("L")
    elif im.mode == "P":
        im = im.convert("RGBA" if "transparency" in im.info else "RGB")
    elif im.mode not in ("L", "LA", "RGB", "RGBA"):
        im = im.convert("RGBA" if "A" in im.mode else "RGB")
    arr = np.asarray(im)  # uint8; float copies are made per channel, not for all at once
    if arr.ndim == 2:
        return arr / 255.0, None, 1
    has_alpha = im.mode in ("LA", "RGBA")
    n = arr.shape[2] - int(has_alpha)
    colour = arr[..., :n].sum(axis=2, dtype=np.uint16) / (255.0 * n)
    return colour, (arr[..., n] / 255.0 if has_alpha else None), n


def read_ros_map(yaml_path: str | os.PathLike[str]) -> Grid:
    """A map_server map as occupancy in [0, 1] with NaN where map_server writes unknown (-1)."""
    fields = read_yaml(Path(yaml_path))
    colour, alpha, n = read_image(fields["image"])
    mode = fields["mode"]
    if mode == "raw":
        percent = np.rint(colour * 255.0)
        return np.where(percent <= 100.0, percent / 100.0, np.nan)
    # trinary averages the alpha channel in with the colours, as both map_servers do
    shade = colour if alpha is None or mode != "trinary" else (colour * n + alpha) / (n + 1)
    occ = shade if fields["negate"] else 1.0 - shade
    hi, lo = fields["occ"], fields["free"]
    ramp = np.clip((occ - lo) / (hi - lo), 0.0, 1.0)  # scale mode's values between thresholds
    grid = np.full(occ.shape, np.nan) if mode == "trinary" else ramp
    grid[occ > hi] = 1.0
    grid[occ < lo] = 0.0
    if mode == "scale" and alpha is not None:
        grid[alpha < 1.0] = np.nan
    return grid
