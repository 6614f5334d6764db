"""The MCAP recorder (DESIGN.md §6): every message the world routes, with the exact bytes.

One file per run. Topic = the Zenoh key; payload = the bytes that travelled; bit-packed channels
declare ``x-commap-bits/1`` and msgpack channels ``x-commap-sim/1`` (schema id 0, no schema).
The scenario and versions go in a metadata record, the true map in an attachment (``.npy``).

The file is chunked, zstd-compressed, with chunk, attachment, data-section and summary CRCs, and
indexed on ``finish``, so indexed readers (Foxglove's ``@mcap/core``) see every message and any
damage is detected (``commap doctor``). A background thread closes the current chunk and flushes
the file every :data:`FLUSH_PERIOD_S`, so a writer killed with SIGKILL loses at most that much;
``commap recover`` turns what it left into a finished file. The file is created exclusively: a
recording is never written over (``overwrite`` replaces an existing file, for ``--force``).
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from mcap.writer import CompressionType, Writer

from protocol.keys import encoding_of

FLUSH_PERIOD_S = 0.5
CHUNK_BYTES = 256 * 1024  # a chunk is also cut at every flush: this bounds only a burst
PROFILE = "commap"


class Recorder:
    """Append-only MCAP recording of one run; thread-safe."""

    def __init__(
        self,
        path: str | Path,
        metadata: dict[str, str],
        truth: npt.NDArray[np.float64],
        overwrite: bool = False,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if overwrite and self.path.is_file():
            self.path.unlink()
        # exclusive unless --force names something that is not a regular file (a device such as
        # /dev/full, a FIFO): that is written to, never unlinked
        special = overwrite and self.path.exists() and not self.path.is_file()
        self._fh = open(self.path, "wb" if special else "xb")  # noqa: SIM115 - closed in finish()
        self._writer = Writer(
            self._fh,
            chunk_size=CHUNK_BYTES,
            compression=CompressionType.ZSTD,
            enable_crcs=True,
            enable_data_crcs=True,
        )
        self._lock = threading.Lock()
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self.messages = 0
        self._unflushed = 0
        self.error: OSError | None = None  # the first write that failed (the run then ends)
        self._closed = False
        self._writer.start(profile=PROFILE, library="commap")
        now = time.time_ns()
        self._writer.add_metadata("commap", metadata)
        buf = io.BytesIO()
        np.save(buf, np.asarray(truth, dtype=np.float64))
        self._writer.add_attachment(now, now, "truth.npy", "application/x-npy", buf.getvalue())
        self._fh.flush()
        self._stop = threading.Event()
        self._flusher = threading.Thread(target=self._flush_loop, name="mcap-flush", daemon=True)
        self._flusher.start()

    def record(self, key: str, payload: bytes, log_time_ns: int | None = None) -> None:
        """Record one message on ``key`` (its channel is created on first use)."""
        t = time.time_ns() if log_time_ns is None else log_time_ns
        with self._lock:
            if self._closed:
                return
            ch = self._channels.get(key)
            if ch is None:
                ch = self._writer.register_channel(key, encoding_of(key), 0)
                self._channels[key] = ch
                self._seq[key] = 0
            try:
                self._writer.add_message(ch, t, bytes(payload), t, self._seq[key])
            except OSError as exn:  # a full disk, a file-size limit: the world ends the run
                self._fail(exn)
                return
            self._seq[key] += 1
            self.messages += 1
            self._unflushed += 1

    def add_metadata(self, name: str, data: dict[str, Any]) -> None:
        with self._lock:
            if not self._closed:
                self._writer.add_metadata(name, {k: str(v) for k, v in data.items()})

    def flush(self) -> None:
        """Close the chunk in progress and push the file to the OS (what the thread does)."""
        with self._lock:
            if self._closed or not self._unflushed:
                return
            try:
                self._writer.flush()
            except OSError as exn:  # a full disk: the world ends the run, naming the file
                self._fail(exn)
                return
            self._unflushed = 0

    def _flush_loop(self) -> None:
        while not self._stop.wait(FLUSH_PERIOD_S):
            self.flush()

    def _fail(self, exn: OSError) -> None:
        if self.error is None:
            self.error = exn
        self._closed = True
        # the file is as complete as the disk let it be; `commap recover` reads it
        with contextlib.suppress(OSError):
            self._fh.close()

    def finish(self) -> None:
        """Write the summary and close the file (idempotent)."""
        self._stop.set()
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._writer.finish()
                self._fh.close()
            except OSError as exn:
                self.error = self.error or exn
