"""A robot's compiled kernels, loaded while it joins, and compiled once between two robots.

numba compiles a kernel on its first use after an install and caches it (``cache=True``): in the
package's ``__pycache__`` directories when they are writable (an editable install, a virtualenv's
``site-packages``), else in numba's user-wide cache (``~/.cache/numba``), or in
``NUMBA_CACHE_DIR`` when that is set. A first run on a machine compiles the planner, the
decoder's bookkeeping and its dual solver (about 13 s of CPU); a later run reads them from the
cache in well under a second.

So a robot starts loading its kernels in a thread the moment it starts (:func:`start`), while it
connects and waits for the world's hello, and takes them when it makes its node (the node's own
``load()`` calls then find them loaded). Two robots on one machine share the work: each group of
kernels is loaded under an exclusive lock file (``fcntl.flock``, released by the kernel if the
process dies), a robot first takes the groups nobody else is loading, then waits for the others
(at most :data:`LOCK_WAIT_S`) and reads them from the cache the other robot just wrote. On a
first demo the Seeker compiles the planner while the Supporter compiles the dual solver, instead
of each compiling everything it needs.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import importlib.util
import logging
import os
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

log = logging.getLogger(__name__)

# the groups of kernels, each loaded by one function (module, name), and who needs which, in the
# order a robot tries them (the roles start with different groups, so two robots split the work)
GROUPS: dict[str, tuple[str, str]] = {
    "planner": ("seeker.incremental", "load"),
    "solver": ("protocol.qp", "load"),
    "bookkeeping": ("protocol.grouping", "load"),
}
NEEDS: dict[str, tuple[str, ...]] = {
    "seeker": ("planner", "bookkeeping", "solver"),
    "supporter": ("solver", "bookkeeping"),
}
LOCK_WAIT_S = 180.0  # a group another process is loading is waited for this long, then loaded
POLL_S = 0.05
SAY_AFTER_S = 1.0  # loading that takes longer than this is said (a first run compiles)


def lock_path(group: str) -> Path:
    """The lock file of ``group`` for this install and cache (one per user: /tmp is shared)."""
    module, _ = GROUPS[group]
    spec = importlib.util.find_spec(module)
    where = f"{spec.origin if spec else module}|{os.environ.get('NUMBA_CACHE_DIR', '')}"
    digest = hashlib.sha256(where.encode()).hexdigest()[:16]
    return Path(tempfile.gettempdir()) / f"commap-kernels-{os.getuid()}-{group}-{digest}.lock"


@contextlib.contextmanager
def _locked(group: str, wait_s: float) -> Iterator[bool]:
    """Hold ``group``'s lock (True), or yield False if it was not free within ``wait_s``."""
    try:
        import fcntl
    except ImportError:  # no flock (Windows): every process loads on its own
        yield True
        return
    try:
        fh = open(lock_path(group), "a+b")  # noqa: SIM115 - closed below
    except OSError:
        yield True  # an unwritable temp directory: load without sharing
        return
    try:
        give_up = time.monotonic() + wait_s
        while True:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError:
                if time.monotonic() >= give_up:
                    yield False
                    return
                time.sleep(POLL_S)
        try:
            yield True
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
    finally:
        fh.close()


def _loader(group: str) -> Callable[[], None]:
    module, name = GROUPS[group]
    loader: Callable[[], None] = getattr(importlib.import_module(module), name)
    return loader


def load(groups: tuple[str, ...], wait_s: float = LOCK_WAIT_S) -> None:
    """Load ``groups``: first every one whose lock is free, then the others as they are freed
    (each waited for at most ``wait_s``, then loaded anyway)."""
    pending = list(groups)
    while pending:
        for group in pending:
            with _locked(group, 0.0) as mine:
                if mine:
                    _loader(group)()
                    pending.remove(group)
                    break
        else:  # all held by other processes: wait for the first, then read it from the cache
            group = pending.pop(0)
            with _locked(group, wait_s):
                _loader(group)()


class Warmup:
    """The kernels of a role, loading in a daemon thread; :meth:`wait` before using them."""

    def __init__(self, role: str, say: Callable[[str], None] | None = None) -> None:
        self.role = role
        self.error: BaseException | None = None
        self.seconds = 0.0
        self._say = say or log.info
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, name="kernels", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        t0 = time.monotonic()
        timer = threading.Timer(SAY_AFTER_S, self._slow)
        timer.daemon = True
        timer.start()
        try:
            load(NEEDS.get(self.role, ()))
        except BaseException as exn:  # the node's own load() raises it again, where it is seen
            self.error = exn
            log.debug("loading the kernels failed", exc_info=True)
        finally:
            timer.cancel()
            self.seconds = time.monotonic() - t0
            self._done.set()

    def _slow(self) -> None:
        if not self._done.is_set():
            self._say(
                "loading the compiled kernels (the first run after an install compiles them, "
                "10-30 s; later runs read them from numba's cache)"
            )

    def wait(self, timeout_s: float | None = None) -> bool:
        """True once the kernels are loaded (or failed: the node's load() then says why)."""
        return self._done.wait(timeout_s)


def start(role: str, say: Callable[[str], None] | None = None) -> Warmup:
    return Warmup(role, say)
