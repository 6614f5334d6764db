"""The Node.js side of the tests: Foxglove's own TypeScript packages (tests/js/package.json,
pinned by package-lock.json; `.ci/deps` installs them, and so does :func:`node_ready`)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

JS = Path(__file__).parent / "js"


def node_ready() -> str | None:
    """None when node and every package of tests/js are there (installing them from the lock
    file if npm can); else why not, for ``pytest.skip``."""
    if shutil.which("node") is None or shutil.which("npm") is None:
        return "node and npm are not installed (CI installs them: .ci/deps)"
    deps = json.loads((JS / "package.json").read_text())["dependencies"]
    if not all((JS / "node_modules" / name / "package.json").is_file() for name in deps):
        r = subprocess.run(
            ["npm", "ci", "--no-audit", "--no-fund", "--prefix", str(JS)],
            capture_output=True,
            text=True,
            timeout=300,
        )
        if r.returncode != 0:
            return f"npm could not install tests/js (offline?): {r.stderr.strip()[-300:]}"
    return None
