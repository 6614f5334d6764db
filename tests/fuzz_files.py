"""Fuzzed scenario and map files through the real command line, in capped child processes.

The invariant (issues 24 and 25): a command given any file either runs (exit 0, or the
documented 3 / 4 of a run that stopped at the step cap or drove through walls) or ends with
exactly one line on stderr and exit 1; never a traceback, never more memory than
:data:`MEMORY_CAP` (``RLIMIT_AS`` in the child), never longer than :data:`TIMEOUT_S`.

The mutations start from small valid files (a 21×21 maze, a 24×24 realistic floor plan, a Moving
AI map, a ROS map_server map, a ``.npy``, a codebook) and change one thing a careless or hostile
user could: a value replaced by an extreme one (negative, zero, huge, tiny, of another type), a
key dropped or duplicated, bytes flipped, cut off or made non-UTF-8, YAML aliases that expand
exponentially, deep nesting, an image header that announces a huge picture.

``python -m tests.fuzz_files --scenarios N --maps N`` runs a campaign and prints the outcome
counts (the figures of the issues); ``tests/test_fuzz_files.py`` runs a few dozen under
Hypothesis.
"""

from __future__ import annotations

import argparse
import json
import random
import resource
import shutil
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO / "tests" / "data" / "maps"
MEMORY_CAP = 2 << 30  # bytes of address space per child: a run of a small map needs < 1 GiB
TIMEOUT_S = 120.0
OK_CODES = (0, 3, 4)  # a run: reached, stopped at the step cap, drove through walls

MAZE = """name = "fuzz-maze"
max_steps = 300
seed = 0
[map]
generator = "maze"
size = 21
seed = 3
loops = 0.1
[seeker]
start = [1, 1]
goal = [19, 19]
window = 3
[supporter]
start = [5, 10]
route = "DDDDDDDDRRRRRRRR"
window = 7
[planner]
a = 0.025
epsilon = 0.501
walls = "measured"
[encoder]
sigma = 3.33
n_m = 12
lambda0 = 0.001
codebook = "default"
method = "paper"
"""

REALISTIC = """name = "fuzz-realistic"
max_steps = 200
seed = 1
vary = "none"
[map]
generator = "realistic"
size = 24
seed = 5
min_room = 7
extra_doors = 0.3
clutter = 0.5
[seeker]
start = [2, 2]
goal = [21, 21]
window = 5
[supporter]
start = [12, 1]
t_max = 12
window = 7
[encoder]
sigma = 10.0
lambda0 = 0.004
"""

MAPFILE = """name = "fuzz-file"
max_steps = 300
[map]
file = "walls.map"
size = 16
resample = "max"
unknown = "occupied"
crop_margin = 0
[seeker]
start = [1, 1]
goal = [14, 14]
window = 3
[supporter]
start = [8, 0]
route = "RRRRRRRRRRRRRRR"
window = 7
[encoder]
sigma = 3.33
codebook = "codebook.json"
"""

SCENARIOS = {"maze.toml": MAZE, "realistic.toml": REALISTIC, "file.toml": MAPFILE}

EXTREMES: tuple[str, ...] = (
    "-1",
    "0",
    "1",
    "-9223372036854775808",
    "9223372036854775807",
    "4000",
    "100000",
    "1e308",
    "-1e308",
    "1e-320",
    "5e-324",
    "1e-12",
    "0.0",
    "-0.5",
    "2.5",
    '"x"',
    '""',
    "true",
    "[]",
    "[1, 2]",
    "[-5, 3]",
    "[100000, 100000]",
    "{}",
    '"' + "\\u00e9" * 300 + '"',
    '"/dev/zero"',
    '"../../../../etc/passwd"',
)


@dataclass(frozen=True, slots=True)
class Outcome:
    kind: str  # "run", "error" (one line, exit 1), "traceback", "blow-up", "hang", "other"
    code: int | None
    stderr: str
    seconds: float

    @property
    def ok(self) -> bool:
        return self.kind in ("run", "error")


def _cap() -> None:  # in the child, before exec
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))


def run_capped(args: list[str], cwd: Path, timeout: float = TIMEOUT_S) -> Outcome:
    """``python -m tools.cli ARGS`` with an address-space cap and a timeout, classified."""
    t0 = time.monotonic()
    p = subprocess.Popen(
        [sys.executable, "-m", "tools.cli", *args],
        cwd=cwd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        errors="replace",
        preexec_fn=_cap,
        env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(REPO), "HOME": str(cwd)},
    )
    try:
        _, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()  # our own child, by its Popen
        p.communicate()
        return Outcome("hang", None, "", time.monotonic() - t0)
    return classify(p.returncode, err, time.monotonic() - t0)


def classify(code: int, err: str, seconds: float) -> Outcome:
    lines = [line for line in err.splitlines() if line.strip()]
    if "MemoryError" in err or code < 0 or "Cannot allocate memory" in err:
        return Outcome("blow-up", code, err, seconds)
    if "Traceback" in err:
        return Outcome("traceback", code, err, seconds)
    if code in OK_CODES:
        return Outcome("run", code, err, seconds)
    if code == 1 and len(lines) == 1:
        return Outcome("error", code, err, seconds)
    return Outcome("other", code, err, seconds)


# ---- scenario mutations ----------------------------------------------------------------------


def _lines_with_values(text: str) -> list[int]:
    return [i for i, line in enumerate(text.splitlines()) if "=" in line]


def mutate_text(rnd: random.Random, text: str) -> str:
    """One structural change to a TOML text (a value replaced, a line dropped or repeated)."""
    lines = text.splitlines()
    kind = rnd.choice(("value", "value", "value", "drop", "repeat", "section"))
    i = rnd.choice(_lines_with_values(text))
    if kind == "value":
        key = lines[i].split("=", 1)[0]
        lines[i] = f"{key}= {rnd.choice(EXTREMES)}"
    elif kind == "drop":
        del lines[i]
    elif kind == "repeat":
        lines.insert(i, lines[i])
    else:
        lines.insert(rnd.randrange(len(lines) + 1), rnd.choice(("[map]", "[seeker]", "[x]")))
    return "\n".join(lines) + "\n"


def mutate_bytes(rnd: random.Random, data: bytes) -> bytes:
    """Flipped, cut, spliced or non-UTF-8 bytes."""
    b = bytearray(data)
    kind = rnd.choice(("flip", "cut", "latin", "nul", "splice"))
    if kind == "flip":
        for _ in range(rnd.randint(1, 4)):
            j = rnd.randrange(len(b))
            b[j] ^= 1 << rnd.randrange(8)
    elif kind == "cut":
        del b[rnd.randrange(len(b)) :]
    elif kind == "latin":
        b[rnd.randrange(len(b)) : 0] = b"\xff\xfe\xe9"
    elif kind == "nul":
        b[rnd.randrange(len(b)) : 0] = b"\x00" * rnd.randint(1, 8)
    else:
        j = rnd.randrange(len(b))
        b[j:j] = bytes(b[: rnd.randrange(len(b))])
    return bytes(b)


def codebook_mutation(rnd: random.Random) -> bytes:
    """A malformed or hostile codebook JSON (or the packaged one, changed)."""
    doc = json.loads((REPO / "protocol" / "data" / "default_codebook.json").read_text())
    kind = rnd.choice(("window", "templates", "block", "deep", "huge", "type", "bytes"))
    if kind == "window":
        doc["window"] = rnd.choice((0, -1, 8, 9, 10**9, 2**70, "7", 7.5, None))
    elif kind == "templates":
        doc["templates"] = rnd.choice(([], {}, [{}], [doc["templates"][0]] * 300, "x"))
    elif kind == "block":
        t = rnd.choice(doc["templates"])
        t["blocks"] = rnd.choice(([[]], [[[0]]], [[[99, 0]]], [[[-1, 0]]], [[[0, 0], [0, 0]]], 5))
    elif kind == "deep":
        return b"[" * 100_000 + b"]" * 100_000
    elif kind == "huge":
        t = doc["templates"][0]
        t["blocks"] = [[[r, c] for r in range(7) for c in range(7)] * 20_000]
    elif kind == "type":
        doc["templates"][0]["name"] = rnd.choice(([], {}, 3, None))
    else:
        return mutate_bytes(rnd, json.dumps(doc).encode())
    return json.dumps(doc).encode()


def write_scenario_case(rnd: random.Random, folder: Path) -> Path:
    """A fuzzed scenario (and the files it names) in ``folder``; returns the scenario's path."""
    shutil.copy(FIXTURES / "walls.map", folder / "walls.map")
    shutil.copy(REPO / "protocol" / "data" / "default_codebook.json", folder / "codebook.json")
    name = rnd.choice(sorted(SCENARIOS))
    text = SCENARIOS[name]
    for _ in range(rnd.choice((1, 1, 1, 2, 3))):
        text = mutate_text(rnd, text)
    data = text.encode()
    roll = rnd.random()
    if roll < 0.15:
        data = mutate_bytes(rnd, data)
    elif roll < 0.3 and name == "file.toml":
        (folder / "codebook.json").write_bytes(codebook_mutation(rnd))
    path = folder / name
    path.write_bytes(data)
    return path


def sweep(folder: Path) -> tuple[Counter[str], list[str]]:
    """Every value line of every base scenario set to every value of :data:`EXTREMES`, loaded
    and validated in this process (``load_scenario`` and ``run_config``, not run): the counts of
    valid scenarios, ``ScenarioError`` lines, and anything else (each such case listed)."""
    from world.episode import run_config
    from world.errors import ScenarioError
    from world.scenario import load_scenario

    shutil.copy(FIXTURES / "walls.map", folder / "walls.map")
    shutil.copy(REPO / "protocol" / "data" / "default_codebook.json", folder / "codebook.json")
    counts: Counter[str] = Counter()
    other: list[str] = []
    for name, text in SCENARIOS.items():
        lines = text.splitlines()
        for i in _lines_with_values(text):
            key = lines[i].split("=", 1)[0]
            for v in EXTREMES:
                path = folder / name
                path.write_text("\n".join([*lines[:i], f"{key}= {v}", *lines[i + 1 :]]) + "\n")
                try:
                    run_config(load_scenario(path), "as")
                    counts["valid"] += 1
                except ScenarioError as exn:
                    counts["error" if "\n" not in str(exn) else "multi-line error"] += 1
                except Exception as exn:  # what the invariant forbids: counted and named
                    counts[type(exn).__name__] += 1
                    other.append(f"{name}: {key.strip()} = {v[:40]}: {exn!r:.120}")
    return counts, other


# ---- map-file mutations ----------------------------------------------------------------------

MAP_FILES = ("walls.map", "lab.yaml", "lab_p5.yaml", "grid.npy", "lab.png")


def _alias_bomb(depth: int, key: str) -> str:
    lines = ["a0: &a0 [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5]"]
    for d in range(1, depth + 1):
        lines.append(f"a{d}: &a{d} [{', '.join([f'*a{d - 1}'] * 9)}]")
    lines += ["image: lab.pgm", f"{key}: *a{depth}"]
    return "\n".join(lines) + "\n"


def yaml_mutation(rnd: random.Random, text: str) -> str:
    kind = rnd.choice(("bomb", "deep", "value", "value", "bytes", "merge"))
    key = rnd.choice(("origin", "resolution", "negate", "occupied_thresh", "free_thresh", "mode"))
    if kind == "bomb":
        return _alias_bomb(rnd.choice((3, 6, 9)), key)
    if kind == "deep":
        depth = rnd.choice((200, 5000, 100_000))
        return f"image: lab.pgm\n{key}: " + "[" * depth + "]" * depth + "\n"
    if kind == "merge":
        return "base: &b {image: lab.pgm, negate: 0}\n<<: *b\n" + f"{key}: {rnd.choice(EXTREMES)}\n"
    if kind == "bytes":
        return mutate_bytes(rnd, text.encode()).decode("latin-1")
    lines = [line for line in text.splitlines() if not line.startswith(key)]
    lines.append(f"{key}: {rnd.choice(EXTREMES).strip(chr(34))}")
    return "\n".join(lines) + "\n"


def pgm_mutation(rnd: random.Random, data: bytes) -> bytes:
    kind = rnd.choice(("dims", "maxval", "bytes", "cut"))
    if kind == "dims":
        w, h = rnd.choice(((100000, 100000), (0, 5), (65535, 65535), (40, 10**9), (-1, 3)))
        body = data.split(b"\n255\n", 1)[-1]
        return b"P5\n%d %d\n255\n" % (w, h) + body
    if kind == "maxval":
        body = data.split(b"\n255\n", 1)[-1]
        return b"P5\n40 24\n%d\n" % rnd.choice((0, 1, 65535, 70000)) + body
    if kind == "cut":
        return data[: rnd.randrange(len(data))]
    return mutate_bytes(rnd, data)


def movingai_mutation(rnd: random.Random, text: str) -> bytes:
    lines = text.splitlines()
    kind = rnd.choice(("height", "width", "terrain", "bytes", "cut"))
    if kind in ("height", "width"):
        i = 1 if kind == "height" else 2
        lines[i] = f"{kind} {rnd.choice(('0', '-3', '999999999', '4000', '1e9', 'x'))}"
    elif kind == "terrain":
        r = rnd.randrange(4, len(lines))
        lines[r] = lines[r][:3] + rnd.choice("?#\x00é ") + lines[r][4:]
    elif kind == "cut":
        lines = lines[: rnd.randrange(len(lines))]
    else:
        return mutate_bytes(rnd, text.encode())
    return ("\n".join(lines) + "\n").encode("utf-8")


def npy_mutation(rnd: random.Random, folder: Path) -> bytes:
    kind = rnd.choice(("header", "values", "dtype", "bytes"))
    arr = np.zeros((20, 20))
    arr[5, :15] = 1.0
    p = folder / "tmp.npy"
    if kind == "values":
        arr[3, 3] = rnd.choice((np.nan, np.inf, -1.0, 2.0))
    elif kind == "dtype":
        arr = rnd.choice((arr.astype(np.complex128), arr.astype(object), arr[None], arr.ravel()))
    np.save(p, arr, allow_pickle=True)
    data = p.read_bytes()
    p.unlink()
    if kind == "header":
        shape = rnd.choice(("(100000, 100000)", "(999999999, 2)", "(-1, 5)", "(4000, 4000)"))
        return data.replace(b"(20, 20)", shape.encode())
    if kind == "bytes":
        return mutate_bytes(rnd, data)
    return data


def write_map_case(rnd: random.Random, folder: Path) -> Path:
    """A fuzzed map file (and its image) in ``folder``; returns the map's path."""
    for f in ("lab.pgm", "lab_p5.pgm", "lab.png", "lab.yaml", "lab_p5.yaml", "walls.map"):
        shutil.copy(FIXTURES / f, folder / f)
    name = rnd.choice(MAP_FILES)
    path = folder / name
    if name in ("lab.yaml", "lab_p5.yaml"):
        if rnd.random() < 0.6:
            path.write_text(yaml_mutation(rnd, path.read_text()), encoding="latin-1")
        else:
            img = folder / ("lab.pgm" if name == "lab.yaml" else "lab_p5.pgm")
            img.write_bytes(pgm_mutation(rnd, img.read_bytes()))
    elif name == "walls.map":
        path.write_bytes(movingai_mutation(rnd, path.read_text()))
    elif name == "grid.npy":
        path.write_bytes(npy_mutation(rnd, folder))
    else:
        path.write_bytes(mutate_bytes(rnd, path.read_bytes()))
        path = folder / "lab_png.yaml"
        path.write_text("image: lab.png\nresolution: 0.05\n")
    return path


# ---- the commands a case goes through -------------------------------------------------------


def scenario_case(seed: int, folder: Path) -> Outcome:
    path = write_scenario_case(random.Random(seed), folder)
    return run_capped(["-q", "run", "--scenario", str(path)], folder)


def map_case(seed: int, folder: Path) -> Outcome:
    path = write_map_case(random.Random(seed), folder)
    out = folder / "new.toml"
    return run_capped(
        ["-q", "scenario", "new", str(path), "--size", "12", "--out", str(out)], folder
    )


def campaign(kind: str, n: int, first: int, base: Path) -> Counter[str]:
    counts: Counter[str] = Counter()
    case = scenario_case if kind == "scenario" else map_case
    for seed in range(first, first + n):
        folder = base / f"{kind}-{seed}"
        folder.mkdir(parents=True)
        o = case(seed, folder)
        counts[o.kind] += 1
        if not o.ok:
            tail = o.stderr.strip().splitlines()[-1:] or [""]
            print(
                f"{kind} seed {seed}: {o.kind} (exit {o.code}, {o.seconds:.0f} s): {tail[0][:160]}"
            )
        shutil.rmtree(folder)
    return counts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=100)
    ap.add_argument("--maps", type=int, default=100)
    ap.add_argument("--first", type=int, default=0, help="first seed")
    ap.add_argument("--sweep", action="store_true", help="also every key x every extreme value")
    ap.add_argument("--dir", type=Path, required=True, help="a scratch folder (emptied)")
    a = ap.parse_args(argv)
    a.dir.mkdir(parents=True, exist_ok=True)
    # compile the kernels once, here (as tests/conftest.py does): a child that compiles them on
    # a busy machine can outlast its timeout and be counted as a hang
    from protocol import grouping, qp
    from seeker import incremental

    grouping.load()
    qp.load()
    incremental.load()
    if a.sweep:
        folder = a.dir / "sweep"
        folder.mkdir(parents=True, exist_ok=True)
        counts, other = sweep(folder)
        print("\n".join(other))
        print("scenario sweep: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    for kind, n in (("scenario", a.scenarios), ("map", a.maps)):
        if n:
            counts = campaign(kind, n, a.first, a.dir)
            print(f"{kind} files: {n}: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
