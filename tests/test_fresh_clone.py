"""What a fresh clone needs ships in it (issue 24): every file a documented command names exists
in the repository, the real maps' sources and licences are recorded, and they stay small."""

from __future__ import annotations

import re
from pathlib import Path

from tests.real_maps import MAPS, MOVINGAI, TURTLEBOT

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
# a path in a shell block that a command reads: under one of the repository's folders
CITED = re.compile(r"(?<![\w./-])((?:benchmarks|tests|world|protocol|docs)/[\w./-]+\.\w+)")
MAX_SHIPPED_BYTES = 3 << 20  # "a few MB at most in total"


def _shell_blocks(text: str) -> list[str]:
    return re.findall(r"```(?:bash|sh|console)?\n(.*?)```", text, flags=re.S)


def test_every_file_a_documented_command_names_is_in_the_repository() -> None:
    missing, seen = [], 0
    for page in PAGES:
        for block in _shell_blocks(page.read_text()):
            assert "../shared" not in block, f"{page.name}: a command reads ../shared"
            for rel in CITED.findall(block):
                seen += 1
                if not (REPO / rel).exists() and not rel.startswith("docs/figures"):
                    missing.append(f"{page.name}: {rel}")
    assert seen >= 3  # the README's own-map commands at least
    assert missing == []


def test_the_own_map_commands_use_the_shipped_maps() -> None:
    readme = REPO / "README.md"
    blocks = "\n".join(_shell_blocks(readme.read_text()))
    assert "benchmarks/suite/maps/turtlebot3_world.yaml" in blocks
    assert TURTLEBOT.is_file() and len(MOVINGAI) == 3


def test_every_shipped_map_has_its_source_and_licence_recorded() -> None:
    sources = (MAPS / "SOURCES.md").read_text()
    files = sorted(p.name for p in MAPS.iterdir() if p.name != "SOURCES.md")
    assert files, MAPS
    for name in files:
        assert f"`{name}`" in sources, f"{name} is not in SOURCES.md"
    assert "Apache-2.0" in sources and "movingai.com" in sources
    total = sum(p.stat().st_size for p in MAPS.iterdir())
    assert total < MAX_SHIPPED_BYTES, total
