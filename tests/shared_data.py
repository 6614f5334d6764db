"""Where the shared real maps are: ``$COMMAP_SHARED_MAPS``, or ``shared/data/maps`` beside the
repository (a clone in /work/main) or beside its worktree folder (/work/wt/<name>)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

_ROOT = Path(__file__).resolve().parents[1]


def _find() -> Path:
    env = os.environ.get("COMMAP_SHARED_MAPS")
    candidates = [Path(env)] if env else []
    candidates += [p / "shared" / "data" / "maps" for p in (_ROOT.parent, _ROOT.parent.parent)]
    for c in candidates:
        if c.is_dir():
            return c
    return candidates[-1]


SHARED_MAPS = _find()
needs_shared = pytest.mark.skipif(
    not SHARED_MAPS.is_dir(), reason=f"shared map data not found at {SHARED_MAPS}"
)
FIXTURES = Path(__file__).resolve().parent / "data" / "maps"
