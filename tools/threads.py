"""No hidden threads: numeric libraries run single-threaded in every commap process.

Parallelism comes from processes (``--jobs``, the three robots, a Dask cluster), so a BLAS or
OpenMP pool inside each process only competes with the others for the same cores (an N²-long
``np.dot`` made OpenBLAS start a thread per core: 2.5× the CPU for 1.4× the wall at 128²).
The thread counts of these libraries are read from the environment when they load, so this is
set once, here, by ``tools/__init__.py`` before anything imports numpy; child processes (pool
workers, robots started by a command) inherit it.

A value the user set wins. ``COMMAP_NUM_THREADS=N`` gives every library ``N`` threads, and
``COMMAP_NUM_THREADS=auto`` leaves them to their own defaults (one per core).
"""

from __future__ import annotations

import os

THREAD_VARS = (
    "OPENBLAS_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


def limit_threads(environ: os._Environ[str] | dict[str, str] = os.environ) -> None:
    """Set each library's thread count to ``COMMAP_NUM_THREADS`` (default 1) unless already set."""
    want = environ.get("COMMAP_NUM_THREADS", "1").strip()
    if want.lower() == "auto":
        return
    if not want.isdigit() or int(want) < 1:
        raise SystemExit(
            f"COMMAP_NUM_THREADS = {want!r}; set it to a positive integer or 'auto' (or unset it)"
        )
    for var in THREAD_VARS:
        environ.setdefault(var, want)
