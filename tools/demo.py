"""``commap demo``: the world and every robot of the scenario as processes on loopback (three
for a pair; a team's 2 Seekers and 3 Supporters are six)."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from protocol.keys import robot
from world.scenario import load_scenario

from .cliutil import new_run_id
from .runtime.net import free_port


def launch(role: str, *args: str, prefix: Sequence[str] = ()) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [*prefix, sys.executable, "-m", "tools.cli", "--quiet", role, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def run_demo(
    scenario: str,
    mode: str,
    timeout_s: float,
    run_id: str | None = None,
    prefix: Mapping[str, Sequence[str]] | None = None,
    speculate: bool = True,
    credentials: str | None = None,
    record_dir: str = "runs",
) -> tuple[int, str, dict]:
    """Start the processes, wait for them (bounded), return (exit code, output, summary).

    ``prefix`` may put a command before a role's (e.g. ``taskset -c 1`` for the benchmark);
    ``speculate=False`` runs the Supporter with ``--no-speculate``; ``credentials`` runs all
    three in the secure mode (docs/security.md)."""
    pre = prefix or {}
    secure = ("--credentials", credentials) if credentials else ()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    run_id = run_id or new_run_id("demo")
    with tempfile.TemporaryDirectory() as tmp:
        summary = Path(tmp) / "summary.json"
        procs = {
            "world": launch(
                "world",
                "--scenario",
                scenario,
                "--mode",
                mode,
                "--listen",
                endpoint,
                "--run-id",
                run_id,
                "--record",
                f"{record_dir}/{run_id}.mcap",
                "--summary",
                str(summary),
                *secure,
                prefix=pre.get("world", ()),
            ),
        }
        scen = load_scenario(scenario)
        robots = [("seeker", i) for i in range(len(scen.seekers))]
        if mode != "u":
            robots += [("supporter", j) for j in range(len(scen.routes))]
        for role, i in robots:
            extra = ("--no-speculate",) if role == "supporter" and not speculate else ()
            procs[robot(role, i, scen.team)] = launch(
                role,
                "--connect",
                endpoint,
                "--run-id",
                run_id,
                "--index",
                str(i),
                *extra,
                *secure,
                prefix=pre.get(role, ()),
            )
        deadline = time.monotonic() + timeout_s
        outputs: dict[str, str] = {}
        try:
            for role, p in procs.items():
                out, _ = p.communicate(timeout=max(1.0, deadline - time.monotonic()))
                outputs[role] = out
        except subprocess.TimeoutExpired:
            for p in procs.values():
                p.kill()
            return 1, f"demo: timed out after {timeout_s:.0f} s", {}
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
                    p.wait()
        codes = {role: p.returncode for role, p in procs.items()}
        text = outputs["world"].strip()
        if any(codes.values()):
            text += "\n" + "\n".join(
                f"{r} exited {c}: {outputs[r].strip()[-400:]}" for r, c in codes.items() if c
            )
            return 1, text, {}
        return 0, text, json.loads(summary.read_text())
