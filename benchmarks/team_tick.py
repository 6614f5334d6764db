"""A team's tick against K, the number of Supporters (issue 21): distributed and in-process.

The Supporters compute in parallel processes, so on a machine with a core per robot a team's
distributed tick should cost about one Supporter's, not K; in one process the K choices are made
one after another, so the per-step cost grows with K. Each K runs the same Seeker with the first
K Supporters of the scenario (``world/data/team.toml``: three sweeps of the realistic map);
every figure is the median tick over the ticks in which the Supporters fly, timed by the world's
loop (``Episode.tick_seconds``), the best of ``--repeat`` rounds. Ratios are against K = 1
measured in the same run; the distributed runs are checked to send the in-process bytes.
On a machine with fewer cores than robots the distributed figure cannot stay flat: the cores
are the limit, and the output says how many there are.

    python benchmarks/team_tick.py [--repeat 2] [--quick]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import tomllib
from pathlib import Path

from tools.demo import run_demo
from tools.experiments.inprocess import run_episode
from world.scenario import scenario_from_dict

QUICK = """
name = "team-tick-quick"
max_steps = 40
[map]
generator = "maze"
size = 21
seed = 3
[[seeker]]
start = [1, 1]
goal = [19, 19]
window = 3
[[supporter]]
start = [5, 10]
route = "DDDDDDDD"
window = 7
[[supporter]]
start = [15, 3]
route = "RRRRRRRR"
window = 7
[[supporter]]
start = [3, 3]
route = "RRRRRRRR"
window = 7
[encoder]
sigma = 3.33
lambda0 = 0.001
"""


def with_supporters(text: str, k: int) -> str:
    """The scenario ``text`` with its first Seeker and its first ``k`` Supporters only."""
    head, *blocks = text.split("\n[[")
    keep, seekers, supporters = [], 0, 0
    for b in blocks:
        if b.startswith("seeker]]"):
            seekers += 1
            if seekers > 1:
                continue
        if b.startswith("supporter]]"):
            supporters += 1
            if supporters > k:
                continue
        keep.append(b)
    return "\n[[".join([head, *keep])


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--mode", default="as", choices=("as", "fi"))
    p.add_argument("--repeat", type=int, default=2, help="rounds; each figure is the best median")
    p.add_argument("--quick", action="store_true", help="a small maze, one round (tests)")
    args = p.parse_args(argv)
    base = QUICK
    if not args.quick:
        import world

        base = (Path(world.__file__).parent / "data" / "team.toml").read_text()
    repeat = 1 if args.quick else args.repeat
    best: dict[str, dict[int, float]] = {"in-process": {}, "distributed": {}}
    with tempfile.TemporaryDirectory() as tmp:
        files = {}
        for k in (1, 2, 3):
            files[k] = Path(tmp) / f"team-k{k}.toml"
            files[k].write_text(with_supporters(base, k))
        for _ in range(repeat):  # rounds: a slow spell of the machine hits every K alike
            for k, path in files.items():
                scen = scenario_from_dict(tomllib.loads(path.read_text()), str(path))
                helped = min(len(r) for r in scen.routes)
                ref = run_episode(scen, args.mode, share_decoder=False)
                inproc = statistics.median(ref.tick_seconds[:helped])
                code, text, summary = run_demo(str(path), args.mode, 900, record_dir=tmp)
                if code:
                    raise SystemExit(f"demo failed (K = {k}):\n{text}")
                if summary["payloads"] != [b.hex() for b in ref.payloads]:
                    raise SystemExit(f"K = {k}: the distributed run sent other bytes")
                dist = statistics.median(summary["tick_seconds"][:helped])
                for name, v in (("in-process", inproc), ("distributed", dist)):
                    best[name][k] = min(v, best[name].get(k, float("inf")))
    print(
        f"team tick, mode {args.mode}, 1 Seeker, K Supporters ({'quick' if args.quick else 'team.toml'}); "
        f"{len(os.sched_getaffinity(0))} cores for {1 + 1 + 3} processes at K = 3"
    )
    for name, per_k in best.items():
        one = per_k[1]
        cells = "   ".join(
            f"K={k}: {v * 1e3:7.2f} ms ({v / one:.2f}x)" for k, v in sorted(per_k.items())
        )
        print(f"  {name + ':':13s} {cells}")


if __name__ == "__main__":
    main()
