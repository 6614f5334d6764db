"""The real maps the tests read, as the repository ships them (``benchmarks/suite/maps/``; their
origins and licences are in its ``SOURCES.md``): a fresh clone runs every test that uses them.

They are the files of ``/work/shared/data/maps`` unchanged (the TurtleBot3 YAML's ``image`` key
names the PGM beside it), 166 kB in all; the small synthetic fixtures are in ``FIXTURES``.
"""

from __future__ import annotations

from pathlib import Path

_ROOT = Path(__file__).resolve().parents[1]
MAPS = _ROOT / "benchmarks" / "suite" / "maps"
TURTLEBOT = MAPS / "turtlebot3_world.yaml"  # ROS map_server, 384 x 384, trinary
TURTLEBOT_PGM = MAPS / "turtlebot3_world.pgm"
ARENA = MAPS / "arena.map"  # Moving AI, 49 x 49
DEN312D = MAPS / "den312d.map"  # Moving AI, 81 rows x 65 columns
MOVINGAI = sorted(MAPS.glob("*.map"))
FIXTURES = Path(__file__).resolve().parent / "data" / "maps"
