"""``commap map`` and ``commap scenario new``: look at a map as a run loads it, make a scenario.

The commands' code lives in ``tools.maps.mapview`` and ``tools.maps.scenario_new`` (numpy, the loaders,
matplotlib); this module only registers them, so ``commap --help`` imports none of that.
"""

from __future__ import annotations

import argparse
import importlib
from typing import Any

from ..cliutil import add_force_arg, command, positive_int


def _lazy(module: str, name: str) -> Any:
    def run(args: argparse.Namespace) -> int:
        return int(getattr(importlib.import_module(module), name)(args))

    return run


def register(sub: Any) -> None:
    m = command(sub, "map", "draw a scenario's map as loaded, with starts, goal and route")
    m.add_argument("scenario", help="realistic | maze | a scenario TOML file")
    m.add_argument("--out", metavar="PNG", help="write a PNG picture here")
    m.add_argument("--ascii", action="store_true", help="print the map in the terminal")
    add_force_arg(m)
    m.set_defaults(func=_lazy("tools.maps.mapview", "cmd_map"))

    s = command(sub, "scenario", "make scenarios")
    ssub = s.add_subparsers(
        dest="scenario_command", required=True, metavar="ACTION", help="new: a scenario for a map"
    )
    n = command(ssub, "new", "write an annotated scenario for a map file")
    n.add_argument("map_file", help="a ROS map_server YAML, a Moving AI .map or a .npy")
    n.add_argument("--size", type=positive_int, default=64, help="cells on the longer side")
    n.add_argument("--out", required=True, help="the scenario TOML to write")
    n.add_argument(
        "--resample", choices=("mean", "max"), default="max", help="max keeps thin walls"
    )
    n.add_argument(
        "--unknown",
        choices=("prior", "free", "occupied"),
        default="prior",
        help="what the map's unknown cells become (prior: 0.5, the decoder's prior)",
    )
    n.add_argument("--crop", choices=("known",), help="crop to the known cells first")
    add_force_arg(n)
    n.set_defaults(func=_lazy("tools.maps.scenario_new", "cmd_scenario_new"))
