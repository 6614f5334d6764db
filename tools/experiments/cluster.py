"""Simulations on a Dask distributed cluster (``--cluster tcp://HOST:8786``).

The experiment's tasks are pure functions of (scenario, seed, simulation index), so where they
run does not change a byte: the cluster gets the same tasks as ``--jobs`` and the results come
back in task order. A worker lost mid-run costs only the tasks it held: the scheduler hands them
to another worker (Dask re-runs a task whose worker died; ``allowed_failures`` bounds how often).
Dask is an optional extra (``pip install 'commap[cluster]'``), imported only here and only when a
command is given ``--cluster``. Every worker must have the same commap installed.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")

CONNECT_TIMEOUT_S = 10


def add_cluster_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--cluster",
        metavar="tcp://HOST:8786",
        help="send the simulations to this Dask scheduler instead of local processes (--jobs)",
    )


class ClusterError(RuntimeError):
    """The cluster cannot be used (Dask missing, scheduler unreachable, a task failing)."""


def cluster_map(address: str, fn: Callable[[T], R], tasks: list[T]) -> Iterator[R]:
    """``fn`` over ``tasks`` on the scheduler at ``address``, yielded in task order."""
    try:
        from distributed import Client
    except ImportError as exn:
        raise ClusterError(
            "--cluster needs Dask: pip install 'commap[cluster]' (dask[distributed])"
        ) from exn
    try:
        client = Client(address, timeout=f"{CONNECT_TIMEOUT_S}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exn:
        raise ClusterError(
            f"cannot reach the Dask scheduler at {address!r} ({exn}); start `dask scheduler` "
            "there and give its address, e.g. --cluster tcp://HOST:8786"
        ) from exn
    with client:
        # pure=False: every task is submitted as its own (no deduplication by argument hash)
        futures: list[Any] = client.map(fn, tasks, pure=False)
        try:
            for fut in futures:
                yield fut.result()
        except Exception as exn:
            raise ClusterError(f"a simulation failed on the cluster: {exn!r}") from exn
        finally:
            client.cancel(futures)
