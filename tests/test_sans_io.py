"""DESIGN.md §2: protocol is sans-IO; seeker and supporter never import each other."""

from __future__ import annotations

import subprocess
import sys


def _modules_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print('\\n'.join(sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(out.stdout.split())


def test_protocol_imports_no_network_or_recording() -> None:
    mods = _modules_after(
        "import protocol, protocol.codebook, protocol.decoder, protocol.knowledge, protocol.messages, "
        "protocol.quantize, protocol.config, protocol.window, protocol.control, protocol.bits, protocol.keys, "
        "protocol.link, protocol.grid"
    )
    assert "zenoh" not in mods
    assert "mcap" not in mods
    assert not {m for m in mods if m.split(".")[0] in ("world", "seeker", "supporter", "tools")}


def test_robots_do_not_import_each_other() -> None:
    seeker = _modules_after("import seeker.agent, seeker.planner")
    supporter = _modules_after("import supporter.agent, supporter.encoder, supporter.weights")
    assert not any(m.startswith("supporter") for m in seeker)
    assert not any(m.startswith("seeker") for m in supporter)
    assert "zenoh" not in seeker | supporter


def test_world_does_not_import_the_robots() -> None:
    mods = _modules_after("import world.episode, world.scenario, world.mapsource, world.recorder")
    assert not any(m.split(".")[0] in ("seeker", "supporter", "tools") for m in mods)
