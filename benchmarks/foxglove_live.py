"""What serving a run live to Foxglove costs the run: the world's tick with ``--foxglove`` and a
connected client against the same run without, measured in the same benchmark run.

Each round runs the three processes on loopback twice, in turn: the plain world, then the world
with ``--foxglove`` and an independent client (Foxglove's ``@foxglove/ws-protocol``,
tests/js/foxglove_client.mjs) subscribed to every view before the robots start. A run's figure
is the median of the world's tick times (``Episode.tick_seconds``, from ``--summary``); each
way's figure is the best of its ``--repeat`` rounds, and the rounds alternate which way runs
first (ABBA), so that a slow spell of the shared machine hits both alike; the median of the
rounds' paired ratios is printed too. The client runs in a session of its own at ``--client-nice`` (19 by default: what
a viewer spends on its own drawing is not the server's cost, and a real viewer usually runs elsewhere; 0 measures a
viewer on the robots' machine competing with them). The target (issue 23): at most 5 % more
per tick. Both runs must send the same bytes (checked); the client's count of estimates is
printed (a client at nice 19 on a busy machine may lag, and the SDK drops what it cannot hold).

    python benchmarks/foxglove_live.py [--scenario realistic] [--repeat 3] [--quick]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import select
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
JS = ROOT / "tests" / "js"
QUICK_SCENARIO = (ROOT / "tests" / "data" / "small-maze.toml").read_text()  # the tests' small maze
TIMEOUT_S = 600.0


def _cli(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "tools.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _wait_line(p: subprocess.Popen[str], needle: str, timeout_s: float) -> None:
    assert p.stdout is not None
    deadline, seen = time.monotonic() + timeout_s, ""
    while time.monotonic() < deadline:
        if select.select([p.stdout], [], [], 0.5)[0]:
            line = p.stdout.readline()
            if not line:
                break
            seen += line
            if needle in line:
                return
        elif p.poll() is not None:
            break
    raise SystemExit(f"no {needle!r} within {timeout_s:.0f} s:\n{seen}")


def one_run(
    scenario: str, tmp: Path, foxglove: bool, client_nice: int = 19
) -> tuple[list[float], list[str], dict]:
    """One run; returns its tick times, its payloads and (with ``foxglove``) what the client got."""
    from tools.runtime.net import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    summary = tmp / f"summary-{time.monotonic_ns()}.json"
    args = [
        "world",
        "--scenario",
        scenario,
        "--listen",
        endpoint,
        "--record",
        "",
        "--summary",
        str(summary),
    ]
    port = free_port()
    procs: list[subprocess.Popen[str]] = []
    client = None
    try:
        world = _cli(*args, *(("--foxglove", str(port)) if foxglove else ()))
        procs.append(world)
        if foxglove:
            _wait_line(world, "Foxglove live view on", 120)
            client = subprocess.Popen(
                ["nice", "-n", str(client_nice), "node", str(JS / "foxglove_client.mjs")]
                + [f"ws://127.0.0.1:{port}", str(TIMEOUT_S)],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                start_new_session=True,
            )
            with contextlib.suppress(OSError), open(f"/proc/{client.pid}/autogroup", "w") as fh:
                fh.write(str(client_nice))  # Linux shares the CPU between sessions first
            procs.append(client)  # type: ignore[arg-type]
            _wait_line(client, "subscribed", 60)
        procs += [_cli("seeker", "--connect", endpoint), _cli("supporter", "--connect", endpoint)]
        for p in procs:
            if p is client:
                continue
            out, _ = p.communicate(timeout=TIMEOUT_S)
            if p.returncode:
                raise SystemExit(f"a process of the run failed ({p.returncode}):\n{out}")
        got: dict = {}
        if client is not None:
            out, err = client.communicate(timeout=120)
            got = json.loads(out.splitlines()[-1])
        doc = json.loads(summary.read_text())
        got["world_cpu_seconds"] = doc["world_cpu_seconds"]
        return list(doc["tick_seconds"]), list(doc["payloads"]), got
    finally:
        for p in procs:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--scenario", default="realistic")
    p.add_argument("--repeat", type=int, default=3, help="rounds; each figure is the best median")
    p.add_argument("--quick", action="store_true", help="one round on a small maze (tests)")
    p.add_argument(
        "--client-nice",
        type=int,
        default=19,
        help="the client's nice value (19: a viewer's own drawing is not the server's cost; 0 "
        "for a viewer competing with the robots on this machine)",
    )
    args = p.parse_args(argv)
    if (
        shutil.which("node") is None
        or not (JS / "node_modules" / "@foxglove" / "ws-protocol").is_dir()
    ):
        raise SystemExit(
            "foxglove_live.py needs node and tests/js's packages (bash .ci/deps installs them)"
        )
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        scenario = args.scenario
        if args.quick:
            args.repeat = 1
            scenario = str(tmp / "small.toml")
            Path(scenario).write_text(QUICK_SCENARIO)
        plain: list[float] = []
        served: list[float] = []
        cpu_plain: list[float] = []  # CPU seconds of a run, its processes' start-up included
        cpu_served: list[float] = []
        world_cpu: list[tuple[float, float]] = []  # the world process's own CPU, without / with
        for r in range(args.repeat):
            # ABBA: odd rounds start with the served run, so a drift of the machine's load
            # within a round favours neither way
            runs = {}
            for foxglove in (False, True) if r % 2 == 0 else (True, False):
                before = resource.getrusage(resource.RUSAGE_CHILDREN)
                runs[foxglove] = one_run(scenario, tmp, foxglove, args.client_nice)
                after = resource.getrusage(resource.RUSAGE_CHILDREN)
                spent = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
                (cpu_served if foxglove else cpu_plain).append(spent)
            (ticks, want, got_p), (ticks_f, bytes_f, got) = runs[False], runs[True]
            world_cpu.append((got_p["world_cpu_seconds"], got["world_cpu_seconds"]))
            plain.append(statistics.median(ticks))
            served.append(statistics.median(ticks_f))
            if bytes_f != want:
                raise SystemExit("the run with --foxglove sent other bytes than the one without")
            estimates = got.get("counts", {}).get("/viz/estimate", 0)  # all, unless it lagged
            views = sum(got["counts"].values())
            print(
                f"round {r + 1}: plain {1e3 * plain[-1]:.2f} ms, with --foxglove and a client "
                f"{1e3 * served[-1]:.2f} ms per tick (median of {len(ticks_f)} ticks); the client "
                f"got {views} view messages, {estimates} estimates of {len(ticks_f)} ticks",
                flush=True,
            )
    base, fox = min(plain), min(served)
    paired = statistics.median(f / b for f, b in zip(served, plain, strict=True))
    print(
        f"CPU of a run, all its processes and their start-up: {statistics.median(cpu_plain):.1f} s "
        f"without, {statistics.median(cpu_served):.1f} s with --foxglove and the client (the "
        "server process's share runs at SCHED_IDLE)"
    )
    print(
        "the world process's own CPU (its start-up and the wait for the robots included; with "
        "--foxglove the robots start once the client has subscribed): "
        f"{statistics.median(w for w, _ in world_cpu):.2f} s without, "
        f"{statistics.median(f for _, f in world_cpu):.2f} s with"
    )
    print(f"load average while measured: {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    print(
        f"scenario {args.scenario if not args.quick else 'small maze (--quick)'}, {args.repeat} round(s)"
    )
    print(f"tick without --foxglove: {1e3 * base:.2f} ms (best median)")
    print(f"tick with --foxglove and a connected client: {1e3 * fox:.2f} ms (best median)")
    print(
        f"serving cost: {100 * (fox / base - 1):+.1f} % per tick (best medians; the median of the "
        f"rounds' paired ratios: {100 * (paired - 1):+.1f} %; target: at most +5 %; client nice "
        f"{args.client_nice})"
    )


if __name__ == "__main__":
    main()
