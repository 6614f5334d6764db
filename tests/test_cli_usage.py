"""One rule for usage errors (exit 64) in every command, -q/-v anywhere, --help's defaults once.

The rule (tools/cliutil.py): the command line itself cannot be used — an option that does not
parse or is out of its range, a value that does not fit the input, an output that exists without
--force. Each command is run in this process (``tools.cli.main``) on a case of each kind it has;
a test fails when a command is added without a case.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from tools.cli import build_parser, main
from tools.cliutil import EXIT_USAGE, Formatter

from .recording_helpers import make_recording, small_scenario


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("usage")
    make_recording(tmp / "run.mcap", small_scenario(tmp))
    taken = tmp / "taken"
    taken.write_text("an earlier output")
    (tmp / "taken.png").write_bytes(b"an earlier picture")
    (tmp / "maze-experiment.png").write_bytes(b"a figure")
    creds = tmp / "creds"
    creds.mkdir()
    (creds / "ca.pem").write_text("an earlier CA")
    return {"rec": tmp / "run.mcap", "taken": taken, "png": tmp / "taken.png", "dir": tmp}


def _leaves(p: argparse.ArgumentParser, name: str = "") -> list[str]:
    subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        return [name.strip()]
    return [leaf for n, sp in subs[0].choices.items() for leaf in _leaves(sp, f"{name} {n}")]


# per command: a bad option value, a value that does not fit the input, an output that exists
CASES: dict[str, list[list[str]]] = {
    "world": [
        ["world", "--pace", "-1"],
        ["world", "--run-id", "a b"],
        ["world", "--record", "{taken}"],
        ["world", "--foxglove", "x:y"],
    ],
    "seeker": [
        ["seeker", "--join-timeout", "0"],
        ["seeker", "--cpu-latency", "x"],
        ["seeker", "--index", "99"],
    ],
    "supporter": [["supporter", "--peer-timeout", "-1"]],
    "demo": [["demo", "--timeout", "0"], ["demo", "--mode", "x"], ["demo", "--cpu-latency", "-1"]],
    "credentials": [["credentials", "{dir}/creds"]],
    "run": [["run", "--encoder", "nope"], ["run", "--json", "{taken}"]],
    "experiment": [
        ["experiment", "--frameworks", "AS:nope"],
        ["experiment", "--sims", "0"],
        ["experiment", "--seed", "-1"],
        ["experiment", "--scenario", "maze", "--sims", "2", "--plot", "{dir}"],
    ],
    "sweep": [["sweep", "--lambdas", "0,abc"], ["sweep", "--lambdas", "0", "--json", "{taken}"]],
    "suite": [["suite", "--frameworks", "FI,U"], ["suite", "--json", "{taken}"]],
    "teams": [
        ["teams", "--sims", "0"],
        ["teams", "--sizes", "2y1"],
        ["teams", "--json", "{taken}"],
    ],
    "seeds": [
        ["seeds", "--seeds", "9-3"],
        ["seeds", "--seeds", "x"],
        ["seeds", "--json", "{taken}"],
    ],
    "map": [["map", "maze", "--out", "{taken}"]],
    "scenario new": [
        ["scenario", "new", "{rec}", "--out", "{taken}"],
        ["scenario", "new", "{rec}", "--out", "x.toml", "--size", "0"],
    ],
    "info": [["info"], ["info", "{rec}", "--bogus"]],
    "doctor": [["doctor"]],
    "replay": [
        ["replay", "{rec}", "--verify", "--rate", "0"],
        ["replay", "{rec}"],
        ["replay", "{rec}", "--foxglove", "99999"],
    ],
    "cat": [
        ["cat", "{rec}", "--ticks", "5:x"],
        ["cat", "{rec}", "--ticks", "9:3"],
        ["cat", "{rec}", "--limit", "0"],
        ["cat", "{rec}", "--start", "yesterday"],
        ["cat", "{rec}", "--start", "+5", "--end", "+1"],
    ],
    "filter": [
        ["filter", "{rec}", "{taken}"],
        ["filter", "{rec}", "{rec}", "--force"],
        ["filter", "{rec}", "{dir}/none.mcap", "--topics", "nothing"],
        ["filter", "{rec}", "{dir}/none.mcap", "--ticks", "x"],
    ],
    "render": [
        ["render", "{rec}", "--out", "{png}"],
        ["render", "{rec}", "--out", "{dir}/img", "--tick", "999"],
        ["render", "{rec}", "--out", "{dir}/one.png", "--gif"],
        ["render", "{rec}", "--out", "{dir}/all.gif", "--tick", "1"],
        ["render", "{rec}", "--out", "{taken}"],
        ["render", "{rec}", "--out", "{dir}/img", "--dpi", "0"],
    ],
    "recover": [["recover", "{rec}", "{taken}"]],
    "export": [["export", "{rec}", "{taken}"], ["export", "{rec}", "{taken}", "--ros2"]],
    "list": [["list", "bogus", "{rec}"]],
    "get": [
        ["get", "attachment", "{rec}", "-n", "nope", "-o", "{dir}/x.bin"],
        ["get", "attachment", "{rec}", "-n", "truth.npy", "-o", "{taken}"],
    ],
    "du": [["du"]],
}


def test_every_command_has_usage_cases() -> None:
    assert set(_leaves(build_parser())) == set(CASES)


@pytest.mark.parametrize(
    "argv", [a for cases in CASES.values() for a in cases], ids=lambda a: " ".join(a)
)
def test_usage_errors_exit_64(argv: list[str], files: dict[str, Path], capsys) -> None:
    args = [a.format(**files) for a in argv]
    before = {p: p.read_bytes() for p in files["dir"].rglob("*") if p.is_file()}
    try:
        code = main(args)
    except SystemExit as exn:  # argparse's own errors
        code = exn.code
    err = capsys.readouterr().err
    assert code == EXIT_USAGE, (args, err)
    lines = [line for line in err.splitlines() if "error:" in line]
    assert len(lines) == 1 and "Traceback" not in err, err
    after = {p: p.read_bytes() for p in files["dir"].rglob("*") if p.is_file()}
    assert after == before  # nothing written, nothing replaced


def test_file_content_errors_stay_1(tmp_path: Path, capsys) -> None:
    """The other side of the rule: what a file holds is not a usage error."""
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"not an mcap file")
    for argv in (["cat", str(bad), "--ticks", "5"], ["list", "chunks", str(bad)], ["du", str(bad)]):
        assert main(argv) == 1, argv
    assert main(["run", "--scenario", str(tmp_path / "nope.toml")]) == 1


def test_quiet_and_verbose_after_the_command(files: dict[str, Path], capsys) -> None:
    p = build_parser()
    assert p.parse_args(["info", "x", "-q"]).quiet is True
    assert p.parse_args(["-q", "info", "x"]).quiet is True
    assert p.parse_args(["info", "x"]).quiet is False
    assert p.parse_args(["scenario", "new", "m", "--out", "o", "-v"]).verbose is True
    assert main(["doctor", str(files["rec"]), "-q"]) == 0
    assert capsys.readouterr().out == ""  # -q after the command silences doctor's OK line
    assert main(["doctor", str(files["rec"])]) == 0
    assert "OK:" in capsys.readouterr().out


DOCS = Path(__file__).resolve().parent.parent / "docs"
DEFAULT = re.compile(r"\bdefault\b(?![_(])")


def _options(p: argparse.ArgumentParser, name: str = "commap"):
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            for n, sp in a.choices.items():
                yield from _options(sp, f"{name} {n}")
        elif a.help and a.help is not argparse.SUPPRESS:
            yield name, a


def test_every_help_shows_a_default_once() -> None:
    twice, missing = [], []
    for name, a in _options(build_parser()):
        text = Formatter(name)._expand_help(a)
        n = len(DEFAULT.findall(text))
        if n > 1:
            twice.append((name, a.option_strings, text))
        has_default = a.default not in (None, False, [], argparse.SUPPRESS) and a.option_strings
        if has_default and n == 0:
            missing.append((name, a.option_strings, text))
    assert not twice and not missing, (twice, missing)


def test_sweep_and_world_help_name_their_defaults_once(capsys) -> None:
    for argv, default in (["sweep", "--help"], "paper,guarded"), (["world", "--help"], "7447"):
        with pytest.raises(SystemExit):
            main(argv)
        out = capsys.readouterr().out
        assert out.count(default) == 1 + (argv[0] == "world"), out  # world: --listen's 0.0.0.0 too


def _subparsers(p: argparse.ArgumentParser, name: str = "") -> dict[str, argparse.ArgumentParser]:
    subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
    out = {name.strip(): p} if not subs else {}
    for n, sp in subs[0].choices.items() if subs else ():
        out.update(_subparsers(sp, f"{name} {n}"))
    return out


@pytest.mark.parametrize(
    "page", ["README.md", *(f"docs/{p.name}" for p in sorted(DOCS.glob("*.md")))]
)
def test_the_documented_command_lines_are_true(page: str) -> None:
    """Every `commap X ...` line of the page's code blocks names a command and only its options;
    the README names every command."""
    text = (Path(__file__).resolve().parent.parent / page).read_text()
    blocks = re.findall(r"```bash\n(.*?)```", text, re.S)
    parsers = _subparsers(build_parser())
    named, wrong = set(), []
    for line in (ln for b in blocks for ln in b.splitlines() if ln.startswith("commap ")):
        words = line.split("#")[0].split()[1:]
        name = " ".join(words[:2]) if " ".join(words[:2]) in parsers else words[0]
        if name not in parsers:
            wrong.append(line)
            continue
        named.add(name)
        options = {s for a in parsers[name]._actions for s in a.option_strings}
        wrong += [
            f"{name} {w}"
            for w in words
            if w.startswith("--") and w.split("=")[0].strip("[]|") not in options
        ]
    assert not wrong, wrong
    if page == "README.md":
        assert named == set(parsers), set(parsers) - named
