"""The first `commap demo` after an install against a warm one (issue 24: "The first run").

A first run compiles the numba kernels (the planner, the decoder's bookkeeping, the dual
solver); later runs read them from numba's cache. The first run is simulated by pointing
``NUMBA_CACHE_DIR`` at an empty temporary directory (numba then neither reads nor writes the
install's own cache), the warm run by running again with the same directory. Each demo runs as
a user would start it (``python -m tools.cli demo``), in a temporary working directory (its
recording goes there). Per run it prints the wall time to the demo's first line and to its end,
and the CPU time of the demo and its children; then the first run's times as multiples of the
warm run's, both measured here, one after the other, on the same machine (the CPU time is what
the compile costs whatever else runs, the wall time what a user waits). It also prints where
numba caches the kernels of this install when ``NUMBA_CACHE_DIR`` is not set.

    python benchmarks/first_run.py            # the default demo (the realistic scenario)
    python benchmarks/first_run.py --quick    # a small maze (the compile is the same)
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SMALL = (ROOT / "tests" / "data" / "small-maze.toml").read_text()  # the tests' small maze


def demo(
    scenario: str, cwd: Path, cache: Path, timeout_s: float
) -> tuple[float, float, float, int]:
    """(seconds to the first line, seconds in all, CPU seconds of the demo and its children,
    exit code) of one `commap demo`. The CPU time does not depend on what else the machine
    runs, the wall time does: both are printed."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(ROOT)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.Popen(
        [sys.executable, "-m", "tools.cli", "demo", "--scenario", scenario],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    assert p.stdout is not None
    first = None
    for _ in p.stdout:  # bounded by the demo's own --timeout (600 s by default)
        first = first or time.perf_counter() - t0
    code = p.wait(timeout_s)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return first or float("nan"), wall, cpu, code


def cache_of_this_install() -> str:
    """Where numba puts the planner's cache when NUMBA_CACHE_DIR is not set (its locator)."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(ROOT)
    code = (
        "from seeker import _kernels\n"
        "cache = getattr(_kernels.walk, '_cache', None)\n"
        "print(getattr(cache, '_cache_path', 'unknown (numba has changed its cache API)'))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    return out.stdout.strip() or out.stderr.strip()[-200:]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="a small maze instead of the default")
    ap.add_argument("--runs", type=int, default=1, help="first/warm pairs (each a new cache)")
    args = ap.parse_args()
    print(f"numba's cache for this install (no NUMBA_CACHE_DIR): {cache_of_this_install()}")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        scenario = "realistic"
        if args.quick:
            (work / "small.toml").write_text(SMALL)
            scenario = "small.toml"
        for k in range(args.runs):
            cache = work / f"numba-{k}"
            cache.mkdir()
            t, c = {}, {}
            for name in ("first", "warm"):
                first_line, total, cpu, code = demo(scenario, work, cache, 900)
                if code != 0:
                    print(f"{name} run: the demo exited {code}", file=sys.stderr)
                    return 1
                t[name], c[name] = total, cpu
                print(
                    f"{name} run: first line after {first_line:.2f} s, {total:.1f} s in all, "
                    f"{cpu:.1f} s of CPU (load average {os.getloadavg()[0]:.1f})",
                    flush=True,
                )
            print(
                f"first run / warm run: {t['first'] / t['warm']:.2f}x wall, "
                f"{c['first'] / c['warm']:.2f}x CPU ({scenario})",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
