"""The world's side of the live Foxglove view (``commap world --foxglove``): the server process
(:mod:`tools.recording.live`) started in a session of its own and fed every recorded message
through a pipe the world never waits on (:class:`Feed`, a :class:`world.node.Tap`), and the
``--foxglove [HOST:]PORT`` rules. Light on purpose: the world imports this, not the views.
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import ipaddress
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import msgpack
import numpy as np
import numpy.typing as npt

from ..cliutil import parse_endpoint

__all__ = ["Feed", "LiveError", "exposure_warning", "is_loopback", "parse_endpoint"]

MAX_BACKLOG_BYTES = 64 << 20  # what the world holds for a server process that fell behind
PIPE_BYTES = 1 << 20  # the pipe's size, asked of the kernel (Linux F_SETPIPE_SZ)
READY_TIMEOUT_S = 60.0  # the server process imports numpy, the agents, the SDK
DRAIN_TIMEOUT_S = 60.0  # at the end of the run, for the server process to show every tick


class LiveError(Exception):
    """The live view cannot start (a port in use, a server process that did not come up)."""


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def exposure_warning(host: str, port: int) -> str | None:
    """The one line said when the live view is served beyond loopback (None on loopback)."""
    if is_loopback(host):
        return None
    return (
        f"warning: the Foxglove live view listens on {host}:{port}, beyond loopback: anyone who "
        "reaches that port can watch the run (the protocol has no authentication); "
        "omit the host to serve on 127.0.0.1"
    )


# ---- the world's side ------------------------------------------------------------------------


class Feed:
    """The world's :class:`world.node.Tap`: a server process (``python -m
    tools.recording.live``) fed every recorded message through a pipe never waited on."""

    def __init__(self, host: str, port: int, say: Callable[[str], None]) -> None:
        self.say = say
        self.buf = bytearray()
        self.dead = False
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "tools.recording.live", "--host", host, "--port", str(port)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            start_new_session=True,  # an autogroup of its own (lowest_priority), and no Ctrl-C
        )
        assert self.proc.stdin is not None and self.proc.stdout is not None
        line = _read_line(self.proc.stdout, READY_TIMEOUT_S)
        if not line.startswith("ready "):
            self._kill()
            raise LiveError(
                line.removeprefix("error ")
                if line.startswith("error ")
                else f"the Foxglove server process did not start within {READY_TIMEOUT_S:.0f} s"
            )
        self.host, self.port = host, int(line.split()[1])
        self.fd = self.proc.stdin.fileno()
        with contextlib.suppress(OSError, AttributeError):
            fcntl.fcntl(self.fd, fcntl.F_SETPIPE_SZ, PIPE_BYTES)
        os.set_blocking(self.fd, False)

    def start(self, meta: dict[str, str], truth: npt.NDArray[np.float64]) -> None:
        buf = io.BytesIO()
        np.save(buf, np.asarray(truth, dtype=np.float64))
        self._send(["start", meta, buf.getvalue()])

    def message(self, key: str, payload: bytes, log_time_ns: int) -> None:
        self._send(["msg", key, bytes(payload), log_time_ns])

    def _send(self, frame: list[Any]) -> None:
        if self.dead:
            return
        self.buf += msgpack.packb(frame)
        if len(self.buf) > MAX_BACKLOG_BYTES:
            self.say(
                f"the Foxglove server fell {len(self.buf) >> 20} MiB behind the run; the live "
                "view stops, the run goes on"
            )
            self._kill()
            return
        self._pump()

    def _pump(self) -> None:
        try:
            while self.buf:
                n = os.write(self.fd, self.buf)
                del self.buf[:n]
        except BlockingIOError:
            pass  # the pipe is full: the rest goes with the next message
        except OSError:
            code = self.proc.poll()
            self.say(
                f"the Foxglove server process ended (exit {code}); the live view stops, the "
                "run goes on"
            )
            self._kill()

    def close(self, timeout_s: float = DRAIN_TIMEOUT_S) -> None:
        """After the run: hand over what is left, let the server show it, stop it (bounded)."""
        if self.dead:
            return
        with contextlib.suppress(OSError):  # the run is over: the server may use the CPU now
            self.proc.send_signal(signal.SIGUSR1)
        deadline = time.monotonic() + timeout_s
        while self.buf and not self.dead and time.monotonic() < deadline:
            select.select([], [self.fd], [], 0.1)
            self._pump()
        if self.dead:
            return
        with contextlib.suppress(OSError):
            assert self.proc.stdin is not None
            self.proc.stdin.close()
        try:
            self.proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            self.say(
                f"the Foxglove server had not shown the whole run {timeout_s:.0f} s after it "
                "ended; stopped"
            )
        self._kill()

    def _kill(self) -> None:
        self.dead = True
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        for f in (self.proc.stdin, self.proc.stdout):
            with contextlib.suppress(OSError):
                if f is not None:
                    f.close()


def _read_line(fh: Any, timeout_s: float) -> str:
    """One line from a pipe, or "" after ``timeout_s`` or at its end."""
    deadline, data = time.monotonic() + timeout_s, b""
    fd = fh.fileno()
    while not data.endswith(b"\n"):
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            return ""
        chunk = os.read(fd, 4096)
        if not chunk:
            break
        data += chunk
    return data.decode(errors="replace").strip()
