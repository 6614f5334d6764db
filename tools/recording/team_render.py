"""``commap render`` of a team's recording: one picture of tick T (docs/protocol.md §14).

One panel for the true map with every Supporter's route (red shades, its window at T a square)
and every Seeker's trail so far (blue shades, start and goal), then one panel per Seeker: its
estimate after tick T, decoded from everything it had received (its own measurements and every
link's abstractions, as ``tools.recording.team`` reads them), with its own trail. Grey levels:
occupancy, 0 (free, white) to 1 (blocked, black); cells a Seeker knows nothing of decode to ½.
Matplotlib's object API with the Agg canvas, as ``tools.recording.render``.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from protocol import keys
from protocol.decoder import Decoder
from protocol.link import SeekerModel

from .model import OptionError, Recording
from .team import _by_key, _senses

SEEKERS = ("#1f5fd6", "#17becf", "#7b4fd6", "#0b3d91")
SUPPORTERS = ("#d62728", "#ff7f0e", "#8c564b", "#e377c2")


def render_team(
    rec: Recording, out: str | Path, tick: int | None, dpi: int = 100
) -> tuple[Path, int]:
    """Draw tick ``tick`` (default the last) of a team's run into the PNG ``out``."""
    cfg = rec.config
    got = _by_key(rec)
    names = [keys.robot("seeker", i, True) for i in range(len(cfg.seekers))]
    sups = [keys.robot("supporter", j, True) for j in range(cfg.supporters)]
    senses = [_senses(got, n) for n in names]
    last = max(len(s) for s in senses) - 1
    if last < 0:
        raise OptionError(f"{rec.path}: no tick was recorded, so there is nothing to draw")
    t_draw = last if tick is None else tick
    if not 0 <= t_draw <= last:
        raise OptionError(f"--tick {tick}: the run has ticks 0 to {last}; give one of them")
    estimates, trails = [], []
    for i, name in enumerate(names):
        model = SeekerModel(cfg, i)
        links = {j: got.get(f"abstraction/{s}/{name}", []) for j, s in enumerate(sups)}
        trail = []
        for s in senses[i][: t_draw + 1]:
            model.seeker_at(s.pos, s.values)
            trail.append(s.pos)
            tick_links = [
                (j, links[j][s.tick]) for j in cfg.helpers(s.tick) if s.tick < len(links[j])
            ]
            if len(tick_links) == len(cfg.helpers(s.tick)):
                model.abstractions(s.tick, tick_links)
        estimates.append(Decoder().decode(model.knowledge).x.reshape(cfg.shape))
        trails.append(trail)
    fig = Figure(figsize=(4 * (1 + len(names)), 4.3), dpi=dpi)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 1 + len(names), squeeze=False)[0]
    axes[0].imshow(rec.truth.reshape(cfg.shape), cmap="Greys", vmin=0, vmax=1)
    axes[0].set_title(f"true map, tick {t_draw}")
    h = cfg.supporter_window // 2
    for j, route in enumerate(cfg.routes[: cfg.supporters]):
        c = SUPPORTERS[j % len(SUPPORTERS)]
        upto = route[: t_draw + 1]
        axes[0].plot([p[1] for p in route], [p[0] for p in route], color=c, lw=0.8, alpha=0.4)
        axes[0].plot([p[1] for p in upto], [p[0] for p in upto], color=c, lw=1.5, label=sups[j])
        if t_draw < len(route):
            r, col = route[t_draw]
            axes[0].add_patch(
                Rectangle((col - h - 0.5, r - h - 0.5), 2 * h + 1, 2 * h + 1, fill=False, ec=c)
            )
    for i, (est, trail) in enumerate(zip(estimates, trails, strict=True)):
        c = SEEKERS[i % len(SEEKERS)]
        goal = cfg.seekers[i].goal
        for ax in (axes[0], axes[1 + i]):
            ax.plot([p[1] for p in trail], [p[0] for p in trail], color=c, lw=1.5)
            ax.plot([goal[1]], [goal[0]], marker="*", color=c, ms=10)
        axes[1 + i].imshow(est, cmap="Greys", vmin=0, vmax=1)
        axes[1 + i].set_title(f"{names[i]}'s estimate after tick {min(t_draw, len(trail) - 1)}")
    axes[0].legend(loc="lower right", fontsize=6)
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    path = Path(out)
    fig.savefig(path)
    return path, t_draw
