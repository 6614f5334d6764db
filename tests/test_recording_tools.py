"""info, replay --verify, cat and the bad-input errors, on recordings made in this process."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from protocol import control
from tools.commands.network import format_summary
from tools.recording.cat import lines
from tools.recording.doctor import diagnose
from tools.recording.grouping import ticks
from tools.recording.info import info
from tools.recording.model import RecordingError, open_recording
from tools.recording.replay import verify
from tools.recording.show import summary_lines
from tools.summary import ZENOH_FRAMING_BYTES
from world.episode import Episode
from world.node import WorldResult

from .recording_helpers import REPORTS, RUN, make_recording, rewrite, small_scenario


def commap(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tools.cli", *args], capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Episode, int]:
    tmp = tmp_path_factory.mktemp("rec")
    ep, fi = make_recording(tmp / "run.mcap", small_scenario(tmp))
    return tmp / "run.mcap", ep, fi


def test_info_recomputes_every_figure(recorded: tuple[Path, Episode, int]) -> None:
    path, ep, fi = recorded
    i = info(open_recording(path))
    assert (i.reached, i.steps, i.ticks) == (ep.reached, ep.steps, ep.steps)
    assert i.cost == ep.cost  # same cells, same order of additions
    assert (i.paper_bits, i.payload_bytes) == (ep.paper_bits, ep.payload_bytes)
    assert (i.path_bits, i.path_bytes, i.abstractions) == (ep.path_bits, ep.path_bytes, ep.messages)
    assert i.fi_bits == fi and i.r_bits == pytest.approx(ep.paper_bits / fi)
    assert i.padding_bits == 8 * ep.payload_bytes - ep.paper_bits
    assert sum(i.theta_histogram.values()) == ep.messages
    want = Counter(ep.thetas)
    assert {int(k.split()[0]): v for k, v in i.theta_histogram.items()} == dict(want)
    assert i.zenoh_framing_bytes == ZENOH_FRAMING_BYTES * (2 * ep.steps + 5 * ep.messages)
    assert i.tcp == REPORTS and i.summary_agrees is True
    topics = {t.topic: t for t in i.topics}
    assert topics[f"commap/{RUN}/abstraction"].bytes == ep.payload_bytes
    assert topics[f"commap/{RUN}/move"].messages == ep.steps
    assert [row["theta"] for row in i.per_tick if "theta" in row] == ep.thetas


def test_info_does_not_copy_the_summary(
    recorded: tuple[Path, Episode, int], tmp_path: Path
) -> None:
    path, ep, _ = recorded
    lie = tmp_path / "lie.mcap"

    def wrong(name: str, d: dict[str, str]) -> dict[str, str]:
        return {**d, "paper_bits": "1", "steps": "2", "cost": "0.5"} if name == "summary" else d

    rewrite(path, lie, metadata=wrong)
    i = info(open_recording(lie))
    assert (i.paper_bits, i.steps, i.cost) == (ep.paper_bits, ep.steps, ep.cost)
    assert i.summary_agrees is False


def test_a_summary_value_that_is_no_number_is_a_disagreement_not_a_crash(
    recorded: tuple[Path, Episode, int], tmp_path: Path
) -> None:
    """A flipped bit made the summary's cost '2.349999999)999956' (found by the bit-flip test
    of recover): info and doctor raised ValueError."""
    path, _, _ = recorded
    bad = tmp_path / "bad.mcap"

    def garbled(name: str, d: dict[str, str]) -> dict[str, str]:
        return {**d, "cost": d["cost"][:4] + ")" + d["cost"][4:]} if name == "summary" else d

    rewrite(path, bad, metadata=garbled)
    assert info(open_recording(bad)).summary_agrees is False
    d = diagnose(bad)
    assert not d.ok and any("metadata 'summary'" in p and "cost" in p for p in d.problems)


def test_summary_lines_are_the_demos(recorded: tuple[Path, Episode, int]) -> None:
    """``info`` prints the lines of ``tools.cli.format_summary`` for the same run."""
    path, ep, fi = recorded
    res = WorldResult(ep, REPORTS, fi, None)
    assert summary_lines(info(open_recording(path))) == format_summary(res)


@pytest.mark.parametrize("mode", ["as", "fi", "u"])
def test_verify_passes_in_every_mode(mode: str, tmp_path: Path) -> None:
    ep, _ = make_recording(tmp_path / "r.mcap", small_scenario(tmp_path), mode)
    v = verify(open_recording(tmp_path / "r.mcap"))
    assert v.ok, v.divergence
    assert v.ticks == ep.steps and v.estimates == ep.steps
    assert v.messages == ep.steps + 2 * ep.messages  # every move, path and abstraction


def _flip(path: Path, out: Path, topic: str, n: int, byte: int, mask: int) -> None:
    count = {"seen": -1}

    def edit(i: int, t: str, data: bytes) -> bytes:
        if t != f"commap/{RUN}/{topic}":
            return data
        count["seen"] += 1
        if count["seen"] != n:
            return data
        b = bytearray(data)
        b[byte % len(b)] ^= mask
        return bytes(b)

    rewrite(path, out, edit)


def test_verify_detects_one_flipped_abstraction_bit(
    recorded: tuple[Path, Episode, int], tmp_path: Path
) -> None:
    path, ep, _ = recorded
    k = next(j for j, p in enumerate(ep.payloads) if len(p) >= 4 and j > 2)
    bad = tmp_path / "flipped.mcap"
    _flip(path, bad, "abstraction", k, 2, 0x10)  # a level bit: still decodes, wrong value
    r = commap("replay", str(bad), "--verify")
    assert r.returncode == 3, r.stdout + r.stderr
    # the message that disagrees: its index in the file, its key and its record
    rec = open_recording(bad)
    m = [m for m in rec.messages if m.suffix == "abstraction"][k]
    which = f"(message #{m.index} on commap/{RUN}/abstraction, record at byte {m.offset})"
    assert f"tick {k}, abstraction {which}: expected" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_verify_detects_a_changed_move(recorded: tuple[Path, Episode, int], tmp_path: Path) -> None:
    path, ep, _ = recorded
    bad = tmp_path / "move.mcap"
    t = ep.steps // 2
    _flip(path, bad, "move", t, -1, 0x01)  # the last byte is the move code: another move
    v = verify(open_recording(bad))
    assert v.divergence is not None and v.divergence.topic == "move"
    assert v.divergence.tick == t and v.ticks == t
    assert v.divergence.msg is not None and v.divergence.msg.suffix == "move"


def test_cat_one_json_object_per_message(recorded: tuple[Path, Episode, int]) -> None:
    path, ep, _ = recorded
    r = commap("cat", str(path))
    assert r.returncode == 0, r.stderr
    docs = [json.loads(line) for line in r.stdout.splitlines()]
    assert len(docs) == len(open_recording(path).messages)
    ab = [d for d in docs if d["type"] == "abstraction"]
    assert [d["fields"]["theta"] for d in ab] == ep.thetas
    assert sum(d["bits"] for d in ab) == ep.paper_bits
    assert [d["tick"] for d in ab] == list(range(ep.messages))
    assert sum(d["bits"] for d in docs if d["type"] == "path") == ep.path_bits
    moves = [d for d in docs if d["type"] == "move"]
    assert [d["fields"]["tick"] for d in moves] == list(range(ep.steps))
    r = commap("cat", str(path), "--topics", "path", "end")
    kinds = {json.loads(line)["type"] for line in r.stdout.splitlines()}
    assert kinds == {"path", "end"}


def test_cat_blocks_are_the_cells_decoded(recorded: tuple[Path, Episode, int]) -> None:
    path, _, _ = recorded
    rec = open_recording(path)
    for doc in lines(rec, ["abstraction"]):
        f = doc["fields"]
        assert len(f["blocks"]) == len(f["levels"]) == f["k"]
        assert doc["bits"] == rec.config.codebook.index_bits + f["k"] * rec.config.n_m
        for block, v in zip(f["blocks"], f["values"], strict=True):
            truth = rec.truth[tuple(zip(*block, strict=True))]
            assert abs(truth.mean() - v) <= 0.5 / 4095 + 1e-6  # the level is the block's mean


# ---- bad input: one line naming the file, the record and the fix; no traceback -----------------


@pytest.fixture(scope="module")
def bad_files(
    recorded: tuple[Path, Episode, int], tmp_path_factory: pytest.TempPathFactory
) -> dict[str, tuple[Path, str]]:
    tmp, good = tmp_path_factory.mktemp("bad"), recorded[0]
    (tmp / "empty.mcap").write_bytes(b"")
    (tmp / "text.mcap").write_text("this is not a recording\n")
    rewrite(good, tmp / "v2.mcap", metadata=lambda n, d: {**d, "protocol_version": "2"})

    return {  # undecodable messages are left out, not refused: tests/test_recording_faults.py
        "empty": (tmp / "empty.mcap", "empty"),
        "not-mcap": (tmp / "text.mcap", "not an MCAP file"),
        "version": (tmp / "v2.mcap", "protocol version 2"),
    }


@pytest.mark.parametrize("case", ["empty", "not-mcap", "version"])
@pytest.mark.parametrize(
    "command", [["info"], ["replay", "--verify"], ["cat"], ["export"], ["render"], ["recover"]]
)
def test_bad_input_is_one_line(
    case: str, command: list[str], bad_files: dict[str, tuple[Path, str]], tmp_path: Path
) -> None:
    bad, why = bad_files[case]
    args = [command[0], str(bad), *command[1:]]
    if command[0] in ("export", "recover"):
        args.append(str(tmp_path / "out.mcap"))
    if command[0] == "render":
        args += ["--out", str(tmp_path / "img")]
    r = commap(*args)
    if command[0] == "recover" and case == "version":
        assert r.returncode == 0, r.stderr  # recover copies any MCAP file, whatever the payloads
        return
    assert r.returncode == 1, r.stdout + r.stderr
    err = r.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert str(bad) in err and why in err, err
    fixes = ("re-record", "pip install", "give a recording", "nothing to recover", "commap cat")
    assert any(f in err for f in fixes), err


def test_version_check_reads_the_hello_too(
    recorded: tuple[Path, Episode, int], tmp_path: Path
) -> None:
    """A Hello of another version is refused even if the metadata claims ours."""
    path = recorded[0]
    out = tmp_path / "hello-v9.mcap"

    def v9(i: int, topic: str, data: bytes) -> bytes:
        if "/hello/" not in topic:
            return data
        h = control.decode(data)
        assert isinstance(h, control.Hello)
        return control.encode(control.Hello(h.run_id, h.role, h.config, version=9))

    rewrite(path, out, v9)
    with pytest.raises(RecordingError, match="protocol version 9"):
        open_recording(out)


def test_a_sense_sent_ahead_is_grouped_with_its_tick(
    recorded: tuple[Path, Episode, int], tmp_path: Path
) -> None:
    """The world records the Supporter's Sense of tick t+1 right after abstraction t (the helper
    records the same order); the reader groups it with its tick, and refuses, in a finished run,
    a Sense of a tick that never began."""
    path, ep, _ = recorded
    rec = open_recording(path)
    kinds = [m.suffix for m in rec.messages]
    ahead = [
        i for i, k in enumerate(kinds) if k == "sense/supporter" and kinds[i - 1] == "abstraction"
    ]
    assert ahead  # the recording does hold Senses sent ahead
    run = ticks(rec)
    helped = [t for t in run.ticks if t.supporter is not None]
    assert len(helped) == len(ep.payloads)
    assert all(t.supporter.tick == t.tick for t in helped)

    seen = {"ahead": False, "abstraction": False}

    def cut_after_first_ahead(i: int, topic: str, data: bytes) -> bytes | None:
        kind = topic.removeprefix(f"commap/{RUN}/")
        if seen["ahead"]:
            return data if kind == "end" or kind.startswith("report/") else None
        seen["ahead"] = kind == "sense/supporter" and seen["abstraction"]
        seen["abstraction"] = kind == "abstraction"
        return data

    orphan = tmp_path / "orphan.mcap"
    rewrite(path, orphan, cut_after_first_ahead)
    run = ticks(open_recording(orphan))  # left out and named, the rest read
    (f,) = [f for f in run.faults if f.msg is not None]
    assert f.key == f"commap/{RUN}/sense/supporter" and "which never began" in f.what
    assert f.what == f"a Supporter Sense of tick {len(run.ticks)}, which never began"
