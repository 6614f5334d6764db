"""The opt-in PM QoS CPU latency request (``--cpu-latency``)."""

from __future__ import annotations

import os
import struct
import subprocess
import sys

import pytest

from tools.runtime import latency
from tools.runtime.latency import LatencyError, cpu_latency


def test_no_request_is_a_no_op() -> None:
    with cpu_latency(None):
        pass


@pytest.mark.parametrize("us", [-1, latency.MAX_LATENCY_US + 1])
def test_out_of_range_is_refused(us: int) -> None:
    with pytest.raises(LatencyError, match="must be in"), cpu_latency(us):
        pass


def test_a_missing_device_names_the_device_and_the_fix(monkeypatch, tmp_path) -> None:
    monkeypatch.setattr(latency, "DEVICE", str(tmp_path / "no-such-device"))
    with (
        pytest.raises(LatencyError, match="no-such-device.*run as root, or leave the flag out"),
        cpu_latency(0),
    ):
        pass


@pytest.mark.skipif(
    not os.access(latency.DEVICE, os.W_OK), reason=f"{latency.DEVICE} is not writable here"
)
def test_the_request_holds_while_open_and_ends_with_it() -> None:
    def current() -> int:
        with open(latency.DEVICE, "rb") as f:  # reading gives the effective system-wide bound
            return int(struct.unpack("i", f.read(4))[0])

    before = current()
    with cpu_latency(0):
        assert current() == 0
    assert current() == before


def test_the_cli_refuses_a_bad_value_as_a_usage_error() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "tools.cli", "seeker", "--cpu-latency", "-3", "--join-timeout", "1"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 64  # a bad option value (issue 24: one rule for usage errors)
    assert "argument --cpu-latency: -3 must be in" in out.stderr
