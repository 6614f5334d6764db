"""An opt-in Linux PM QoS request that keeps idle CPUs out of deep sleep while a process runs.

A lockstep tick is a chain of short compute bursts separated by waits: each process sleeps until
the previous one has answered. On a machine whose idle CPUs halt (every virtual machine, and
bare metal in deep C-states), each wake-up costs tens to hundreds of microseconds and the burst
that follows runs on cold caches. Writing a latency bound to ``/dev/cpu_dma_latency`` and holding
the file open asks the kernel to use only idle states that wake within the bound (0: poll), which
is what real-time and low-latency setups do (``tuned``'s latency-performance profile, ROS 2
real-time guides). The request is system-wide, lasts exactly as long as the file is open, and
needs write access to the device (root). See ``docs/performance.md`` for what it changes.
"""

from __future__ import annotations

import argparse
import os
import struct
from collections.abc import Iterator
from contextlib import contextmanager

DEVICE = "/dev/cpu_dma_latency"
MAX_LATENCY_US = 2_000_000_000  # the device takes a signed 32-bit number of microseconds


class LatencyError(Exception):
    """The CPU latency request could not be made (no such device, no permission)."""


def _latency_us(text: str) -> int:
    """``--cpu-latency``'s value, checked when parsed (a bad one is a usage error, exit 64)."""
    try:
        us = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a whole number of microseconds"
        ) from None
    if not 0 <= us <= MAX_LATENCY_US:
        raise argparse.ArgumentTypeError(f"{us} must be in [0, {MAX_LATENCY_US}] microseconds")
    return us


def add_latency_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--cpu-latency",
        type=_latency_us,
        metavar="US",
        default=None,
        help=f"hold a PM QoS request on {DEVICE} (0: idle CPUs poll instead of sleeping) "
        "for the life of the process; lowers the per-tick cost on machines whose CPUs halt "
        "when idle; needs root",
    )


@contextmanager
def cpu_latency(us: int | None) -> Iterator[None]:
    """Hold a CPU wake-up latency bound of ``us`` microseconds (``None``: do nothing)."""
    if us is None:
        yield
        return
    if not 0 <= us <= MAX_LATENCY_US:
        raise LatencyError(f"--cpu-latency {us} must be in [0, {MAX_LATENCY_US}] microseconds")
    try:
        fd = os.open(DEVICE, os.O_WRONLY)
    except OSError as exn:
        raise LatencyError(
            f"--cpu-latency needs write access to {DEVICE} ({exn.strerror}); "
            "run as root, or leave the flag out"
        ) from None
    try:
        os.write(fd, struct.pack("i", us))
        yield
    finally:
        os.close(fd)
