"""Figures a paper would show: per-framework spread of r_time and r_bits, and the λ₀ trade-off.

Pure functions from result dictionaries to PNG files; matplotlib with the Agg backend (no screen).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .experiment import FRAMEWORKS  # noqa: E402

COLOURS = {"FI": "#1f77b4", "AS": "#d62728", "U": "#7f7f7f"}
METHOD_COLOURS = {"paper": "#d62728", "route": "#2ca02c", "guarded": "#9467bd"}


def plot_experiment(tb: dict[str, Any], out: Path, title: str) -> list[Path]:
    """Box plots of C_i / C_best per framework and of AS's per-simulation bit ratio."""
    out.mkdir(parents=True, exist_ok=True)
    rows = tb["rows"]
    cols = tb.get("paper", {}).get("columns", list(FRAMEWORKS))
    costs = {f: [r["runs"][c]["cost"] for r in rows] for f, c in zip(FRAMEWORKS, cols, strict=True)}
    best = [min(costs[f][i] for f in FRAMEWORKS) for i in range(len(rows))]
    ratios = {f: [c / b for c, b in zip(costs[f], best, strict=True)] for f in FRAMEWORKS}
    bits = [
        r["runs"][cols[1]]["paper_bits"] / r["runs"]["FI"]["paper_bits"]
        for r in rows
        if r["runs"]["FI"]["paper_bits"]
    ]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 4), gridspec_kw={"width_ratios": [3, 1]})
    parts = ax1.boxplot(
        [ratios[f] for f in FRAMEWORKS],
        tick_labels=["Fully-Informed", "Abstraction Sel.", "Uninformed"],
        showmeans=True,
        patch_artist=True,
    )
    for patch, f in zip(parts["boxes"], FRAMEWORKS, strict=True):
        patch.set_facecolor(COLOURS[f])
        patch.set_alpha(0.5)
    ax1.set_ylabel("C_i / C_best  (r_time per simulation)")
    ax1.set_title(f"{title}: time ratio, {len(rows)} simulations (triangle = mean)")
    ax1.grid(axis="y", alpha=0.3)
    ax2.boxplot([bits], tick_labels=["AS / FI"], showmeans=True)
    ax2.set_ylabel("bits sent by AS / bits sent by FI")
    ax2.set_title("r_bits")
    ax2.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    path = out / f"{title}-experiment.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]


def plot_sweep(sweep: dict[str, Any], out: Path, title: str) -> Path:
    """Mean r_oracle against mean r_bits for each λ₀, one curve per encoder method, with FI
    and U as reference points."""
    out.mkdir(parents=True, exist_ok=True)
    curves = sweep.get("methods") or {"paper": sweep["points"]}
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for method, pts in curves.items():
        ax.plot(
            [p["r_bits"] for p in pts],
            [p["r_oracle"] for p in pts],
            "-o",
            color=METHOD_COLOURS.get(method, COLOURS["AS"]),
            label=f"AS ({method} encoder), one point per λ₀",
        )
        for i, p in enumerate(pts):  # alternate sides so that close points stay readable
            ax.annotate(
                f"λ₀={p['lambda0']:g}",
                (p["r_bits"], p["r_oracle"]),
                textcoords="offset points",
                xytext=(6, 6 if i % 2 else -12),
                fontsize=7,
            )
    ax.plot(
        [1.0],
        [sweep["FI"]["r_oracle"]],
        "s",
        color=COLOURS["FI"],
        markersize=9,
        label="FI (all new cells)",
    )
    ax.plot(
        [0.0],
        [sweep["U"]["r_oracle"]],
        "^",
        color=COLOURS["U"],
        markersize=9,
        label="U (no Supporter)",
    )
    ax.set_xlabel("bits sent / bits FI sends  (r_bits)")
    ax.set_ylabel("accumulated cost / optimal cost  (mean)")
    ax.set_title(f"{title}: bandwidth against time, {sweep['sims']} simulations per point")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = out / f"{title}-sweep.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
