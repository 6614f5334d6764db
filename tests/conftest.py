from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

import tools  # noqa: F401  before numpy: the tests compute single-threaded, as the robots do

from .procs import SMALL_SCENARIO, Procs

REPO = Path(__file__).resolve().parents[1]


def pytest_configure(config: pytest.Config) -> None:
    """Compile the numba kernels once, before xdist starts its workers: on a fresh checkout the
    cache is empty, and every worker and every robot process a test starts would otherwise
    compile them at once (seconds each on 2 cores, past the tests' short peer timeouts). Later
    processes read the cache."""
    if hasattr(config, "workerinput"):
        return  # an xdist worker: the controller has compiled them already
    from protocol import grouping, qp
    from seeker import incremental

    grouping.load()
    qp.load()
    incremental.load()


def _listing(d: Path) -> dict[str, tuple[int, int]]:
    if not d.is_dir():
        return {}
    return {str(p.relative_to(d)): (p.stat().st_size, p.stat().st_mtime_ns) for p in d.rglob("*")}


@pytest.fixture(scope="session", autouse=True)
def runs_untouched() -> Iterator[None]:
    """Tests write only into temporary directories: the user's ``runs/`` (where a world records
    by default, under the working directory) is the same after the tests as before them."""
    dirs = sorted({REPO / "runs", Path.cwd() / "runs"})
    before = {d: _listing(d) for d in dirs}
    yield
    for d in dirs:
        after = _listing(d)
        new = sorted(set(after) - set(before[d]))
        changed = sorted(k for k in before[d] if after.get(k) != before[d][k])
        assert not new and not changed, f"tests wrote into {d}: new {new}, changed {changed}"


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    """The small maze scenario of the process tests, as a file."""
    p = tmp_path / "small.toml"
    p.write_text(SMALL_SCENARIO)
    return p


@pytest.fixture
def procs(tmp_path: Path) -> Iterator[Procs]:
    """Processes a test starts, all killed by PID at the end."""
    ps = Procs(tmp_path)
    try:
        yield ps
    finally:
        ps.kill_all()
