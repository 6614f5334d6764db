"""Real TCP bytes of this process's connections, read from the OS (``ss -tin``, iproute2).

Zenoh's Python wheel exposes no byte counters, so each robot reads the kernel's counters for its
own sockets at the end of a run and reports them to the world.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import subprocess

log = logging.getLogger(__name__)
_FIELDS = ("bytes_sent", "bytes_acked", "bytes_received", "segs_out", "segs_in")


def tcp_counters(pid: int | None = None, port: int | None = None) -> dict[str, int]:
    """Sum of the kernel's TCP counters over the established sockets of ``pid`` (default: us).

    ``port`` keeps only connections with that local or remote port. Returns ``{}`` if ``ss`` is
    not installed (install iproute2).
    """
    ss = shutil.which("ss")
    if ss is None:
        log.warning("ss (iproute2) not found: real TCP bytes cannot be measured; install iproute2")
        return {}
    pid = os.getpid() if pid is None else pid
    out = subprocess.run(
        [ss, "-tinpH", "state", "established"], capture_output=True, text=True, timeout=10
    ).stdout
    totals = dict.fromkeys(_FIELDS, 0)
    totals["connections"] = 0
    sockets: list[tuple[str, str]] = []
    for line in out.splitlines():
        if line[:1].isspace() and sockets:
            sockets[-1] = (sockets[-1][0], sockets[-1][1] + line)
        elif line.strip():
            sockets.append((line, ""))
    for head, info in sockets:
        if f"pid={pid}," not in head:
            continue
        if port is not None and not re.search(rf":{port}\s", head + " "):
            continue
        totals["connections"] += 1
        for f in _FIELDS:
            m = re.search(rf"\b{f}:(\d+)", info)
            if m:
                totals[f] += int(m.group(1))
    return totals
