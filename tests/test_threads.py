"""Numeric libraries start no thread pools in a commap process unless asked."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tools.threads import THREAD_VARS, bit_identity_warning, limit_threads

# a long dot product is what made OpenBLAS wake a thread per core
PROBE = (
    "import tools, numpy as np; np.dot(np.ones(1 << 20), np.ones(1 << 20)); "
    "print(open('/proc/self/status').read().split('Threads:')[1].split()[0])"
)


def _threads(**env: str) -> int:
    clean = {k: v for k, v in os.environ.items() if k not in THREAD_VARS + ("COMMAP_NUM_THREADS",)}
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env=clean | env, capture_output=True, text=True, check=True
    )
    return int(out.stdout.strip())


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux /proc")
def test_a_commap_process_runs_one_thread() -> None:
    assert _threads() == 1
    if (os.cpu_count() or 1) >= 2:  # the opt-out gives the libraries their pools back
        assert _threads(COMMAP_NUM_THREADS="auto") > 1
        assert _threads(COMMAP_NUM_THREADS="2") == 2


def test_the_user_s_own_setting_wins() -> None:
    env = {"OMP_NUM_THREADS": "3"}
    limit_threads(env)
    assert env["OMP_NUM_THREADS"] == "3" and env["OPENBLAS_NUM_THREADS"] == "1"
    env = {"COMMAP_NUM_THREADS": "auto"}
    limit_threads(env)
    assert set(env) == {"COMMAP_NUM_THREADS"}


def test_a_bad_setting_is_one_clear_error() -> None:
    with pytest.raises(SystemExit, match="COMMAP_NUM_THREADS"):
        limit_threads({"COMMAP_NUM_THREADS": "many"})


def test_a_robot_with_blas_threads_is_warned_of_its_bytes() -> None:
    env: dict[str, str] = {}
    limit_threads(env)
    assert bit_identity_warning(env) is None  # the default: one thread, identical bytes
    env = {"COMMAP_NUM_THREADS": "auto"}
    limit_threads(env)
    why = bit_identity_warning(env)
    assert why is not None and "OPENBLAS_NUM_THREADS=unset" in why and "set them to 1" in why
    env = {"COMMAP_NUM_THREADS": "2"}
    limit_threads(env)
    assert "OMP_NUM_THREADS=2" in (bit_identity_warning(env) or "")


def test_the_tests_compute_as_the_robots_do() -> None:
    """The test session is single-threaded too (tests/conftest.py imports tools first), so an
    in-process episode here gives the bytes a robot process gives (the polish rounds by threads)."""
    env = {"COMMAP_NUM_THREADS": os.environ.get("COMMAP_NUM_THREADS", "1")}
    limit_threads(env)
    assert all(os.environ.get(v) == env.get(v) for v in THREAD_VARS)
