"""The price of the secure mode and of the outage-tolerant lockstep, and the time to resume.

Per-tick cost (``Episode.tick_seconds``, the world's own clock around each tick, read from the
run's stats rather than its wall time, which start-up and shutdown dominate). The machine may be
loaded by others, so the ways are measured in *rounds*: each round runs every way once, in an
order that alternates (A B C, C B A, A B C, ...) so that a drift of the load hits each way alike,
and each run gives one figure, its median tick. Within a round the ratios are taken (open /
before, secure / open, secure / before); what is reported is the median over the rounds of each
way's median tick, the median of the per-round ratios and their spread (lowest, highest), and the
load average before and after:

- open: ``commap demo`` as it is (outage-tolerant lockstep: tick tags, repeats dropped);
- secure: the same with ``--credentials`` (mutual TLS + access control);
- before: the demo of git revision ``--before`` (default: the commit before this issue's work),
  extracted to a temporary directory and run from there: the lockstep without outage tolerance.

Every run must send the in-process bytes. Then the time to resume: a run with the Supporter
frozen (SIGSTOP) for ``--freeze`` seconds mid-run, once with the lease at the peer timeout (the
link stays up, TCP delivers what was queued) and once with a 1 s lease (the link closes; the
robot reconnects and the world sends the tick's Senses again): the seconds from SIGCONT to the
next Move seen on the network.

    python benchmarks/network.py [--scenario realistic] [--rounds 5] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tarfile
import tempfile
import threading
import time
from pathlib import Path

import zenoh

from tools.demo import run_demo
from tools.experiments.inprocess import run_episode
from tools.runtime.credentials import create
from tools.runtime.net import connect_client, free_port, zenoh_config
from world.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
BEFORE = "26da110"  # the last commit before outage tolerance and the secure mode
TARGET = 0.10  # at most 10 % more per tick (issue 13)
QUICK_SCENARIO = """
name = "quick"
max_steps = 300
[map]
generator = "maze"
size = 21
seed = 3
[seeker]
start = [1, 1]
goal = [19, 19]
window = 3
[supporter]
start = [5, 10]
route = "DDDDDDDDRRRRRRRR"
window = 7
[encoder]
sigma = 3.33
lambda0 = 0.001
"""

BEFORE_RUN = """
import json, sys
from tools.demo import run_demo
code, text, summary = run_demo(sys.argv[1], "as", 600)
print(json.dumps({"code": code, "text": text, "summary": summary}))
"""


def before_tree(rev: str, into: Path) -> Path:
    """Revision ``rev`` of this repository, extracted to ``into`` (git archive)."""
    data = subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", rev], capture_output=True, check=True
    ).stdout
    tar = into / "before.tar"
    tar.write_bytes(data)
    with tarfile.open(tar) as t:
        t.extractall(into / "before", filter="data")
    return into / "before"


def run_before(tree: Path, scenario: str) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    p = subprocess.run(
        [sys.executable, "-c", BEFORE_RUN, scenario],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    if p.returncode:
        raise SystemExit(f"the demo of {BEFORE} failed:\n{p.stderr[-2000:]}")
    out = json.loads(p.stdout.strip().splitlines()[-1])
    if out["code"]:
        raise SystemExit(f"the demo of {BEFORE} failed:\n{out['text']}")
    return dict(out["summary"])


def resume_seconds(scenario: str, freeze_s: float, lease_ms: int | None, tmp: Path) -> float:
    """Seconds from SIGCONT of a frozen Supporter to the next Move on the network."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    extra: list[str] = []
    if lease_ms is not None:
        conf = tmp / f"lease-{lease_ms}.json5"
        conf.write_text(f"{{ transport: {{ link: {{ tx: {{ lease: {lease_ms} }} }} }} }}")
        extra = ["--config", str(conf)]
    cli = [sys.executable, "-m", "tools.cli"]
    world = [*cli, "world", "--scenario", scenario, "--listen", endpoint, "--run-id", "b1"]
    world += ["--record", "", "--pace", "0.05", *extra]
    procs = [
        subprocess.Popen(world, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
        subprocess.Popen([*cli, "seeker", "--connect", endpoint], stdout=subprocess.DEVNULL),
        subprocess.Popen(
            [*cli, "supporter", "--connect", endpoint, *extra], stdout=subprocess.DEVNULL
        ),
    ]
    moves: list[float] = []
    got = threading.Event()
    args = argparse.Namespace(config=None, connect=endpoint)
    try:
        conf = zenoh_config(args, router=False)
        with connect_client(conf, "bench", endpoint, 60, lambda _: None) as s:

            def on_move(_: zenoh.Sample) -> None:
                moves.append(time.monotonic())
                got.set()

            sub = s.declare_subscriber("commap/b1/move", on_move)
            deadline = time.monotonic() + 120
            while len(moves) < 5 and time.monotonic() < deadline:
                time.sleep(0.05)
            os.kill(procs[2].pid, signal.SIGSTOP)
            time.sleep(freeze_s)
            got.clear()
            t0 = time.monotonic()
            os.kill(procs[2].pid, signal.SIGCONT)
            ok = got.wait(120)
            sub.undeclare()
        if not ok:
            raise SystemExit("no move after the Supporter came back")
        for p in procs:
            p.wait(timeout=300)
        if any(p.returncode for p in procs):
            raise SystemExit("the run with a frozen Supporter did not complete")
        return max(0.0, min(m for m in moves if m >= t0) - t0)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()


def _load(avg: tuple[float, float, float]) -> str:
    return " ".join(f"{x:.2f}" for x in avg)


def _ratio(a: list[float], b: list[float]) -> str:
    """The per-round ratios a/b: their median, spread, and how it reads against the target."""
    rs = sorted(x / y for x, y in zip(a, b, strict=True))
    med = statistics.median(rs)
    verdict = "within" if med <= 1 + TARGET else "over"
    return (
        f"{med - 1:+.1%} per tick (median of {len(rs)} rounds; lowest {rs[0] - 1:+.1%}, "
        f"highest {rs[-1] - 1:+.1%}; ratio of the medians "
        f"{statistics.median(a) / statistics.median(b) - 1:+.1%}): {verdict} the "
        f"{TARGET:.0%} target"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--scenario", default="realistic")
    p.add_argument(
        "--rounds", type=int, default=5, help="rounds of one run of each way (alternating order)"
    )
    p.add_argument("--before", default=BEFORE, help="the git revision to compare with")
    p.add_argument("--freeze", type=float, default=20.0)
    p.add_argument("--quick", action="store_true", help="a small maze, 2 rounds, a 2 s freeze")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        scenario, rounds, freeze = args.scenario, args.rounds, args.freeze
        if args.quick:
            (tmp / "quick.toml").write_text(QUICK_SCENARIO)
            scenario, rounds, freeze = str(tmp / "quick.toml"), 2, 2.0
        want = [b.hex() for b in run_episode(load_scenario(scenario), "as").payloads]
        creds = tmp / "creds"
        create(creds, ["localhost", "127.0.0.1"])
        tree = before_tree(args.before, tmp)

        def mine(credentials: str | None) -> list[float]:
            code, text, summary = run_demo(
                scenario, "as", 900, credentials=credentials, record_dir=str(tmp / "runs")
            )
            if code:
                raise SystemExit(f"demo failed:\n{text}")
            if summary["payloads"] != want:
                raise SystemExit("the distributed run sent other bytes than the in-process one")
            return list(summary["tick_seconds"])

        def before() -> list[float]:
            summary = run_before(tree, scenario)
            if summary["payloads"] != want:
                raise SystemExit(f"the demo of {args.before} sent other bytes")
            return list(summary["tick_seconds"])

        ways = {"before": before, "open": lambda: mine(None), "secure": lambda: mine(str(creds))}
        load0 = os.getloadavg()
        medians: dict[str, list[float]] = {k: [] for k in ways}
        for r in range(rounds):
            order = list(ways) if r % 2 == 0 else list(reversed(ways))
            for name in order:
                medians[name].append(statistics.median(ways[name]()))
            print(
                f"  round {r + 1}/{rounds} ({' '.join(order)}): "
                + ", ".join(f"{k} {medians[k][-1] * 1e3:.2f}" for k in ways)
                + f" ms/tick; load {os.getloadavg()[0]:.2f}",
                flush=True,
            )
        load1 = os.getloadavg()
        print(
            f"scenario {load_scenario(scenario).name}: {rounds} rounds, median tick of each run; "
            f"load average (1, 5, 15 min) {_load(load0)} before, {_load(load1)} after"
        )
        for k in ways:
            m = statistics.median(medians[k])
            print(f"  {k:>7}: {m * 1e3:8.3f} ms/tick (median of the rounds)")
        for label, a, b in (
            ("outage-tolerant lockstep (open / before)", "open", "before"),
            ("secure mode over open (secure / open)", "secure", "open"),
            ("secure mode over before (secure / before)", "secure", "before"),
        ):
            print(f"  {label}: {_ratio(medians[a], medians[b])}")
        for label, lease in (("lease = peer timeout", None), ("1 s lease (link closes)", 1000)):
            dt = resume_seconds(scenario, freeze, lease, tmp)
            print(f"  resume after a {freeze:.0f} s freeze, {label}: {dt:.3f} s to the next Move")


if __name__ == "__main__":
    main()
