"""No hidden threads: numeric libraries run single-threaded in every commap process.

Parallelism comes from processes (``--jobs``, the three robots, a Dask cluster), so a BLAS or
OpenMP pool inside each process only competes with the others for the same cores (an N²-long
``np.dot`` made OpenBLAS start a thread per core: 2.5× the CPU for 1.4× the wall at 128²).
The thread counts of these libraries are read from the environment when they load, so this is
set once, here, by ``tools/__init__.py`` before anything imports numpy; child processes (pool
workers, robots started by a command) inherit it.

A value the user set wins. ``COMMAP_NUM_THREADS=N`` gives every library ``N`` threads, and
``COMMAP_NUM_THREADS=auto`` leaves them to their own defaults (one per core).

The thread count is also part of the decoder's arithmetic: BLAS splits a matrix product
between its threads, and the rounding of the decoder's canonical polish (``protocol/qp.py``)
follows the split. Measured on the QPs of two realistic AS episodes: with 2 OpenBLAS threads
instead of 1, 135 of 831 decoded estimates differed in their last bits (≤ 4e-15). So a robot
run with a thread count other than 1 can decode differently from its peer and from an
in-process run (:func:`bit_identity_warning`, logged by every robot).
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


# the variables that set the thread count of the BLAS numpy and scipy call
_BLAS_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")


def bit_identity_warning(environ: os._Environ[str] | dict[str, str] = os.environ) -> str | None:
    """Why this process's decodes may differ in their last bits from a default robot's, or
    ``None`` when its BLAS runs one thread (module docstring)."""
    loose = [f"{v}={environ.get(v, 'unset')}" for v in _BLAS_VARS if environ.get(v) != "1"]
    if not loose:
        return None
    return (
        f"BLAS may run more than one thread here ({', '.join(loose)}): the decoder's rounding "
        "depends on the thread count, so this robot's estimates can differ in their last bits "
        "from its peer's and from an in-process run; unset COMMAP_NUM_THREADS and the "
        "*_NUM_THREADS variables (or set them to 1) on every robot for identical bytes"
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
