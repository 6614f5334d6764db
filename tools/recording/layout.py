"""The Foxglove layout shipped for commap's views (``docs/foxglove/commap-layout.json``), built
with Foxglove's own layout types (``foxglove.layouts``, part of ``foxglove-sdk``).

Three panels: the Seeker's estimate with its trail, its plan, every robot's cell and window
and the Supporter's route so far (3D panel, top-down); the true map with the Supporter's whole
route and the Seeker's trail (3D panel); and the bits: Σ n_θ and each tick's n_θ (Plot panel).
The grids use the 3D panel's "RGBA fields" colour mode (white free, black blocked, as
``commap render``). Regenerate the shipped file with ``python -m tools.recording.layout
docs/foxglove/commap-layout.json`` (a test checks it is current).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

SEEKER, SUPPORTER = "#1f77b4", "#d62728"  # the colours of render and the scene entities


def layout_json() -> str:
    """The layout, as Foxglove's ``Import layout`` reads it."""
    import foxglove.layouts as fl

    def grid() -> fl.BaseRendererGridTopicSettings:
        return fl.BaseRendererGridTopicSettings(
            visible=True, color_mode="rgba-fields", interpolation_method="nearestNeighbor"
        )

    def line(colour: str, width: float = 0.15) -> fl.BaseRendererPosesTopicSettings:
        return fl.BaseRendererPosesTopicSettings(
            visible=True, type="line", line_width=width, gradient=(colour, colour)
        )

    top_down = fl.ThreeDeeCameraState(perspective=False, phi=0.0, theta_offset=0.0, distance=80)
    estimate = fl.ThreeDeePanel(
        title="Seeker's estimate, trail, plan; robots and windows",
        config=fl.ThreeDeeConfig(
            follow_tf="map",
            camera_state=top_down,
            topics={
                "/viz/estimate": grid(),
                "/viz/trail": line(SEEKER, 0.25),
                "/viz/plan": line("#2ca02c"),
                "/viz/supporter": line(SUPPORTER, 0.25),
                "/viz/robots": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
            },
        ),
    )
    truth = fl.ThreeDeePanel(
        title="True map, the Supporter's route, the Seeker's trail",
        config=fl.ThreeDeeConfig(
            follow_tf="map",
            camera_state=top_down,
            topics={
                "/viz/true_map": grid(),
                "/viz/supporter_route": line(SUPPORTER),
                "/viz/trail": line(SEEKER, 0.25),
            },
        ),
    )
    bits = fl.PlotPanel(
        title="Bits: Σ n_θ and n_θ per tick",
        config=fl.PlotConfig(
            paths=[
                fl.PlotSeries(value="/viz/bits.bits", label="Σ n_θ", color=SUPPORTER),
                fl.PlotSeries(value="/viz/bits.n_theta", label="n_θ", color=SEEKER),
            ],
            show_legend=True,
        ),
    )
    content = fl.SplitContainer(
        direction="row",
        items=[
            fl.SplitItem(proportion=3, content=estimate),
            fl.SplitItem(
                proportion=2,
                content=fl.SplitContainer(
                    direction="column",
                    items=[fl.SplitItem(proportion=3, content=truth), fl.SplitItem(content=bits)],
                ),
            ),
        ],
    )
    return fl.Layout(content=content).to_json()


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    text = json.dumps(json.loads(layout_json()), indent=2, ensure_ascii=False) + "\n"
    if args:
        Path(args[0]).write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
