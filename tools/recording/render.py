"""``commap render``: pictures of a recorded run in the manner of the paper's Fig. 5.

Two panels per tick: the true map (from the recording's attachment) with the Supporter's whole
route, and the Seeker's estimate after tick T — what it moved on, recomputed by a fresh Seeker
agent fed the recorded messages (:func:`tools.recording.replay.replay_steps`) — with the cells it has
traversed (blue), its current plan (green), the Supporter's route so far (red), the Supporter's
window at T (red square) and the Seeker's own window (blue square). Grey levels are occupancy on
one fixed scale, 0 (free, white) to 1 (blocked, black); cells the Seeker knows nothing about
decode to ½. Matplotlib's object API with the Agg canvas: no global pyplot state.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle
from matplotlib.ticker import MaxNLocator
from PIL import Image

from protocol.config import RunConfig

from .grouping import ticks
from .info import decode_run
from .model import OptionError, Recording, RecordingError
from .replay import Step, replay_steps

Cell = tuple[int, int]
TRAIL, PLAN, ROUTE, GOAL = "#1f5fd6", "#1a9e3a", "#d62728", "#f2b705"
FRAME_MS, LAST_FRAME_MS = 120, 2000
MAX_GIF_FRAMES = 2000


ONE_FILE = (".png", ".gif")  # an --out with one of these suffixes is one file, not a directory


@dataclass(frozen=True, slots=True)
class Plan:
    """The files a render writes: a PNG per tick drawn, and the animation (or none)."""

    pngs: dict[int, Path]
    gif: Path | None

    @property
    def files(self) -> list[Path]:
        return [*self.pngs.values(), *([self.gif] if self.gif is not None else [])]


def plan(run_id: str, n: int, out: str | Path, tick: int | None, gif: bool) -> Plan:
    """What ``render`` writes for ``--out``: ``FILE.png`` is one picture (``--tick T``, or the
    last tick), ``FILE.gif`` the animation of every tick alone, anything else a directory of
    ``<run>-tickNNNN.png`` (every tick, or ``--tick T``) and, with ``--gif``, ``<run>.gif``.
    Raises :class:`OptionError` for options that do not fit."""
    if tick is not None and not 0 <= tick < n:
        raise OptionError(f"--tick {tick} is outside the recorded ticks 0..{n - 1}")
    p = Path(out)
    kind = p.suffix.lower()
    if kind == ".png":
        if gif:
            raise OptionError(
                f"--out {p} is one PNG picture; for an animation give --out FILE.gif, or a "
                "directory with --gif"
            )
        return Plan({n - 1 if tick is None else tick: p}, None)
    if kind == ".gif":
        if tick is not None:
            raise OptionError(
                f"--out {p} is the animation of every tick; for tick {tick} alone give "
                "--out FILE.png"
            )
        return Plan({}, p)
    if p.exists() and not p.is_dir():
        raise OptionError(f"--out {p} is a file, not a directory; give a directory")
    chosen = [tick] if tick is not None else list(range(n))
    return Plan(
        {t: p / f"{run_id}-tick{t:04d}.png" for t in chosen}, p / f"{run_id}.gif" if gif else None
    )


@dataclass
class Rendered:
    pngs: list[Path] = field(default_factory=list)
    gif: Path | None = None
    ticks: int = 0


def _xy(cells: list[Cell]) -> tuple[list[int], list[int]]:
    return [c for _, c in cells], [r for r, _ in cells]


def _grid_axes(ax: Any, cfg: RunConfig) -> list[Artist]:
    """Axis limits and labels of a map panel; the start and goal marks (returned)."""
    rows, cols = cfg.shape
    ax.set_xlim(-0.5, cols - 0.5)
    ax.set_ylim(rows - 0.5, -0.5)
    ax.set(xlabel="column", ylabel="row")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    start = ax.plot(*_xy([cfg.seeker_start]), marker="s", ms=8, color=TRAIL, mec="white", ls="")
    goal = ax.plot(*_xy([cfg.goal]), marker="*", ms=17, color=GOAL, mec="black", ls="")
    return [*start, *goal]


def _key(color: str, label: str, **style: Any) -> Line2D:
    return Line2D([], [], color=color, label=label, **style)


def _legend(cfg: RunConfig) -> list[Artist]:
    sw, bw = cfg.seeker_window, cfg.supporter_window
    dot = {"marker": "o", "mec": "white", "ls": ""}
    items: list[Artist] = [
        _key(TRAIL, "cells the Seeker traversed", lw=2.5, marker="s", ms=3),
        _key(PLAN, "the Seeker's current plan", lw=2.2, ls="--"),
        _key(TRAIL, "the Seeker (■ its start)", ms=10, **dot),
        _key(GOAL, "the goal", marker="*", ms=14, mec="black", ls=""),
        Patch(fill=False, ec=TRAIL, lw=1.8, label=f"Seeker's {sw}×{sw} window (measured)"),
    ]
    if cfg.mode != "u":
        items += [
            _key(ROUTE, "the Supporter's route (right: so far)", lw=2),
            _key(ROUTE, "the Supporter", ms=9, **dot),
            Patch(fill=False, ec=ROUTE, lw=1.8, label=f"Supporter's {bw}×{bw} window (abstracted)"),
        ]
    return items


class _Frame:
    """One figure, laid out and drawn once; each frame redraws only what changes (blitting:
    otherwise rendering the text of the static axes, legend and colour bar dominates)."""

    def __init__(self, rec: Recording, dpi: int) -> None:
        cfg = self.cfg = rec.config
        self.fig = Figure(figsize=(13, 7), dpi=dpi, layout=ConstrainedLayoutEngine(h_pad=0.1))
        self.canvas = FigureCanvasAgg(self.fig)
        ax_true, ax = self.ax_true, self.ax = self.fig.subplots(1, 2)
        style = {"cmap": "gray_r", "vmin": 0.0, "vmax": 1.0, "interpolation": "nearest"}
        ax_true.imshow(rec.truth, **style)
        self.est = ax.imshow(np.full(cfg.shape, 0.5), **style)
        _grid_axes(ax_true, cfg)
        marks = _grid_axes(ax, cfg)
        route = list(cfg.supporter_route) if cfg.mode != "u" else []
        ax_true.plot(*_xy(route), color=ROUTE, lw=2, alpha=0.85)
        ax_true.plot(*_xy(route[:1]), marker="o", ms=8, color=ROUTE, mec="white", ls="")
        ax_true.set_title("true map" + (", with the Supporter's whole route" if route else ""))
        (self.route,) = ax.plot([], [], color=ROUTE, lw=2, alpha=0.85)
        (self.trail,) = ax.plot([], [], color=TRAIL, lw=2.5, marker="s", ms=3)
        (self.plan,) = ax.plot([], [], color=PLAN, lw=2.2, ls="--")
        (self.supporter,) = ax.plot([], [], marker="o", ms=9, color=ROUTE, mec="white", ls="")
        (self.seeker,) = ax.plot([], [], marker="o", ms=11, color=TRAIL, mec="white", ls="")
        self.swin = self._square(cfg.seeker_window, TRAIL)
        self.bwin = self._square(cfg.supporter_window, ROUTE)
        bar = self.fig.colorbar(self.est, ax=[ax_true, ax], shrink=0.75, pad=0.02)
        bar.set_label("occupancy: 0 free (white) … 1 blocked (black); unknown cells = 0.5")
        self.fig.legend(handles=_legend(cfg), loc="outside lower center", ncol=4, frameon=False)
        self.title = self.fig.suptitle("run · tick", fontsize=13)
        ax.set_title("the Seeker's estimate after tick\nθ")  # two lines, as every caption
        self.canvas.draw()  # lay out once, then keep the positions
        self.fig.set_layout_engine("none")
        self.moving: list[Artist] = [
            self.est, self.route, self.trail, self.plan, *marks, self.supporter, self.seeker,
            self.swin, self.bwin, *ax.spines.values(), ax.title, self.title,
        ]  # fmt: skip
        for artist in self.moving:
            artist.set_animated(True)
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)

    def _square(self, size: int, color: str) -> Rectangle:
        r = Rectangle((0, 0), size, size, fill=False, ec=color, lw=1.8, alpha=0.9)
        self.ax.add_patch(r)
        return r

    def draw(self, step: Step, trail: list[Cell], caption: str) -> None:
        """Tick ``step.tick``: the Seeker at ``trail[-1]`` with its estimate and plan after it."""
        cfg = self.cfg
        self.est.set_data(step.estimate.reshape(cfg.shape))
        self.trail.set_data(*_xy(trail))
        self.plan.set_data(*_xy(step.plan))
        self.seeker.set_data(*_xy(trail[-1:]))
        pos, h = trail[-1], cfg.seeker_window // 2
        self.swin.set_xy((pos[1] - h - 0.5, pos[0] - h - 0.5))
        flying = cfg.mode != "u" and step.tick < cfg.t_max
        flown = list(cfg.supporter_route[: step.tick + 1]) if cfg.mode != "u" else []
        self.route.set_data(*_xy(flown))
        self.supporter.set_data(*_xy(flown[-1:] if flying else []))
        self.bwin.set_visible(flying)
        if flying:
            b, h = cfg.supporter_route[step.tick], cfg.supporter_window // 2
            self.bwin.set_xy((b[1] - h - 0.5, b[0] - h - 0.5))
        self.ax.set_title(caption)
        self.canvas.restore_region(self.background)
        for a in self.moving:
            self.fig.draw_artist(a)

    def image(self) -> Image.Image:
        return Image.fromarray(np.asarray(self.canvas.buffer_rgba())[..., :3].copy())


def render(
    rec: Recording,
    out: str | Path,
    tick: int | None = None,
    gif: bool = False,
    dpi: int = 90,
    overwrite: bool = False,
    progress: Callable[[Iterator[Any], int], Iterator[Any]] | None = None,
) -> Rendered:
    """PNGs (one per tick, or only ``tick``) and optionally an animated GIF of every tick, as
    :func:`plan` lays them out for ``out``.

    Files that exist are refused before any drawing unless ``overwrite`` (:class:`OptionError`);
    ``progress`` wraps the replay of the ticks (a progress bar)."""
    rec.require_whole("render")
    run = ticks(rec)
    n = len(run.ticks)
    if n == 0:
        raise RecordingError(f"{rec.path}: no tick was recorded, so there is nothing to draw")
    todo = plan(rec.run_id, n, out, tick, gif)
    there = [f for f in todo.files if f.exists()]
    if there and not overwrite:
        raise OptionError(
            f"{there[0]} exists ({len(there)} of the files to draw do); give another --out, or "
            "--force to replace them"
        )
    for f in todo.files:
        f.parent.mkdir(parents=True, exist_ok=True)
    gif = todo.gif is not None
    last = max(todo.pngs, default=-1)
    frame, res = _Frame(rec, dpi), Rendered(ticks=n)
    dec = decode_run(rec, run)
    names = [t.name for t in rec.config.active_codebook.templates]
    frames: list[Image.Image] = []
    palette: Image.Image | None = None
    paper_bits = 0
    title = (
        f"run {rec.run_id} · scenario {rec.scenario.get('name', '?')} · {rec.config.mode.upper()}"
    )
    wrap = progress or (lambda it, n: it)
    for t, step in wrap(replay_steps(rec, run), len(run.ticks)):
        if t.tick > last and not gif:
            break
        got = dec.link[t.tick].received if t.tick < len(dec.link) else None
        paper_bits += got.bits if got is not None else 0
        wanted = t.tick in todo.pngs
        if not (wanted or gif):
            continue
        caption = f"the Seeker's estimate after tick {t.tick} (of 0..{n - 1}), what it moves on"
        if got is not None:
            caption += (
                f"\nθ = {got.theta} '{names[got.theta]}': {_values(len(got.blocks))}, "
                f"n_θ = {got.bits} bits · Σ n_θ so far {paper_bits} bits"
            )
        elif rec.config.mode == "u":
            caption += "\nuninformed (U): no Supporter"
        else:
            caption += f"\nno abstraction: the Supporter's route ended at tick {rec.config.t_max}"
        frame.title.set_text(f"{title} · tick {t.tick}")
        frame.draw(step, dec.trail[: t.tick + 1], caption)
        image = frame.image()
        if wanted:
            p = todo.pngs[t.tick]
            image.save(p, format="PNG", compress_level=3)
            res.pngs.append(p)
        if gif and len(frames) < MAX_GIF_FRAMES:
            # one palette for the whole animation, from the first frame (its colour bar holds
            # every grey): no flicker between frames, and mapping to it is fast
            palette = palette or image.quantize(255, Image.Quantize.MEDIANCUT)
            frames.append(image.quantize(palette=palette, dither=Image.Dither.NONE))
    if todo.gif is not None and frames:
        res.gif = todo.gif
        durations = [FRAME_MS] * (len(frames) - 1) + [LAST_FRAME_MS]
        frames[0].save(res.gif, save_all=True, append_images=frames[1:], duration=durations, loop=0)
    return res


def _values(k: int) -> str:
    return f"{k} value" + ("" if k == 1 else "s")
