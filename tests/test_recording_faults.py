"""A stranger's bytes never cost the recording: info, cat, render, doctor and replay read a
recording that holds malformed or unexpected messages to the end, name each one (key, tick, what
was wrong), exit 3, and otherwise print what they print for the clean recording."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from mcap.records import Channel, Message

from protocol import control
from tools.recording.info import info
from tools.recording.mcapio import RecordWriter, scan
from tools.recording.model import open_recording

from .recording_helpers import RUN, make_recording, small_scenario
from .test_recording_tools import commap

BOGUS_CHANNEL = 9999
RENDER_TICK = 10  # a tick after every injected message


def _key(suffix: str) -> str:
    return f"commap/{RUN}/{suffix}"


def inject(src: Path, dst: Path, plan: dict[tuple[int, str], list[tuple[str, bytes]]]) -> None:
    """Copy ``src`` with the project's writer, adding ``plan[(tick, suffix)]`` — (key suffix,
    bytes) — right before the recorded message ``suffix`` of that tick ("+move": right after
    the tick's Move). Injected messages take the log time of their neighbour."""
    sc = scan(src)
    w = RecordWriter(dst, sc.header)
    channels: dict[str, int] = {}
    tick = -1

    def put(log_time: int, extra: list[tuple[str, bytes]]) -> None:
        for suffix, data in extra:
            if _key(suffix) not in channels:  # a key the recording never had
                ch = Channel(
                    id=BOGUS_CHANNEL,
                    topic=_key(suffix),
                    message_encoding="x-commap-bits/1",
                    metadata={},
                    schema_id=0,
                )
                w.copy(ch)
                channels[_key(suffix)] = BOGUS_CHANNEL
            ch_id = channels[_key(suffix)]
            w.copy(
                Message(channel_id=ch_id, log_time=log_time, data=data, publish_time=0, sequence=0)
            )

    for loc in sc.records:
        r = loc.record
        if isinstance(r, Channel):
            channels[r.topic] = r.id
        if isinstance(r, Message):
            topic = next(t for t, i in channels.items() if i == r.channel_id)
            suffix = topic.removeprefix(f"commap/{RUN}/")
            if suffix == "sense/seeker":
                tick += 1
            put(r.log_time, plan.get((tick, suffix), []))
            w.copy(r)
            if suffix == "move":
                put(r.log_time, plan.get((tick, "+move"), []))
            continue
        w.copy(r)
    w.finish()


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("faults")
    clean = tmp / "clean.mcap"
    make_recording(clean, small_scenario(tmp))
    rec = open_recording(clean)
    paths = [m.data for m in rec.messages if m.suffix == "path"]
    moves = [m.data for m in rec.messages if m.suffix == "move"]
    plan = {
        (3, "abstraction"): [("abstraction", b"\xff" * 40)],  # garbage, before the real one
        (5, "path"): [("path", paths[5][:-1])],  # the tick's own Path, cut short
        (6, "move"): [("bogus", b"a stranger's key")],  # a key of no protocol message
        (7, "move"): [("move", control.encode(control.Move(999, 0)))],  # a tick that never began
        (8, "+move"): [("move", moves[8])],  # the same Move again
    }
    bad = tmp / "bad.mcap"
    inject(clean, bad, plan)
    return {"clean": clean, "bad": bad, "tmp": tmp}


# key suffix, tick, and a piece of what was wrong, for each injected message, in file order
EXPECTED = [
    ("abstraction", 3, "undecodable bytes"),
    ("path", 5, "undecodable bytes"),
    ("bogus", 6, "unexpected key"),
    ("move", 7, "a Move of tick 999 during tick 7 (tick 999 never began)"),
    ("move", 8, "a duplicate of message #"),
]


def _check_problem_lines(stderr: str, command: str, bad: Path) -> None:
    lines = [ln for ln in stderr.splitlines() if ": problem: " in ln]
    assert len(lines) == len(EXPECTED), stderr
    for line, (suffix, tick, what) in zip(lines, EXPECTED, strict=True):
        assert line.startswith(f"commap {command}: problem: {bad}: message #"), line
        assert f" on {_key(suffix)}, tick {tick}: " in line and what in line, line
        assert line.endswith("; left out"), line
    assert f"read with {len(EXPECTED)} problems (exit 3)" in stderr, stderr
    assert "Traceback" not in stderr


def test_info_reads_past_every_bad_message(files: dict[str, Path]) -> None:
    clean, bad = (
        commap("info", str(files["clean"]), "--json"),
        commap("info", str(files["bad"]), "--json"),
    )
    assert clean.returncode == 0 and clean.stderr == "", clean.stderr
    assert bad.returncode == 3, bad.stderr
    _check_problem_lines(bad.stderr, "info", files["bad"])
    a, b = json.loads(clean.stdout), json.loads(bad.stdout)
    assert a["problems"] == []
    got = [(p["key"], p["tick"], p["left_out"]) for p in b["problems"]]
    assert got == [(_key(s), t, True) for s, t, _ in EXPECTED]
    assert all(w in p["what"] for p, (_, _, w) in zip(b["problems"], EXPECTED, strict=True))
    # every figure but the file's own facts is the clean recording's: the bits, the trail, ...
    file_facts = {"file", "file_bytes", "topics", "chunks", "crcs_checked", "problems"}
    file_facts.add("messages")  # the file's count, the bad messages included
    assert {k: v for k, v in b.items() if k not in file_facts} == {
        k: v for k, v in a.items() if k not in file_facts
    }
    assert a["abstractions"] > 5 and b["paper_bits"] == a["paper_bits"] > 0
    # ... and the topics list what the file holds, the stranger's key too
    assert {t["topic"] for t in b["topics"]} == {t["topic"] for t in a["topics"]} | {_key("bogus")}
    text = commap("info", str(files["bad"]))  # the text output: the same lines on stderr
    assert text.returncode == 3 and "summary" in text.stdout
    _check_problem_lines(text.stderr, "info", files["bad"])


def _cat(path: Path) -> tuple[int, str, list[dict[str, Any]]]:
    r = commap("cat", str(path))
    return r.returncode, r.stderr, [json.loads(ln) for ln in r.stdout.splitlines()]


def test_cat_shows_the_bad_messages_and_the_rest_as_recorded(files: dict[str, Path]) -> None:
    code_a, err_a, a = _cat(files["clean"])
    code_b, err_b, b = _cat(files["bad"])
    assert code_a == 0 and err_a == "" and not [d for d in a if d["type"] == "fault"]
    assert code_b == 3
    _check_problem_lines(err_b, "cat", files["bad"])
    faults = [d for d in b if d["type"] == "fault"]
    assert [(d["topic"], d["tick"]) for d in faults] == [(_key(s), t) for s, t, _ in EXPECTED]
    assert faults[0]["fields"]["hex"] == "ff" * 40 and "undecodable" in faults[0]["fields"]["error"]

    def strip(docs: list[dict[str, Any]]) -> list[dict[str, Any]]:  # the index moves on
        return [{k: v for k, v in d.items() if k != "index"} for d in docs if d["type"] != "fault"]

    assert strip(b) == strip(a)


def test_render_draws_what_the_clean_recording_draws(files: dict[str, Path]) -> None:
    out = {}
    for name in ("clean", "bad"):
        d = files["tmp"] / f"img-{name}"
        r = commap("render", str(files[name]), "--out", str(d), "--tick", str(RENDER_TICK))
        assert r.returncode == (0 if name == "clean" else 3), r.stderr
        if name == "bad":
            _check_problem_lines(r.stderr, "render", files["bad"])
        (png,) = d.glob("*.png")
        out[name] = png.read_bytes()
    assert out["bad"] == out["clean"]


def test_doctor_and_replay_name_each_bad_message(files: dict[str, Path]) -> None:
    r = commap("doctor", str(files["bad"]))
    assert r.returncode == 3, r.stdout + r.stderr
    lines = [ln for ln in r.stdout.splitlines() if "message #" in ln]
    assert len(lines) == len(EXPECTED), r.stdout
    for line, (suffix, tick, what) in zip(lines, EXPECTED, strict=True):
        assert f" on {_key(suffix)}, tick {tick}: " in line and what in line, line
    r = commap("replay", str(files["bad"]), "--verify")
    assert r.returncode == 3 and "verified" in r.stdout, r.stdout + r.stderr
    assert "(the messages left out excepted)" in r.stdout
    _check_problem_lines(r.stderr, "replay", files["bad"])


def test_a_tick_that_lost_its_path(files: dict[str, Path]) -> None:
    """A Path replaced by bytes that do not decode: left out, the tick named as lacking its
    Path, every other tick read; replay --verify names the first tick that differs."""
    tmp, clean = files["tmp"], files["clean"]
    rec = open_recording(clean)
    path5 = [m for m in rec.messages if m.suffix == "path"][5]
    cut = tmp / "cut.mcap"
    sc = scan(clean)
    w = RecordWriter(cut, sc.header)
    for loc in sc.records:
        r = loc.record
        if isinstance(r, Message) and loc.offset == path5.offset and r.data == path5.data:
            r = Message(r.channel_id, r.log_time, r.data[:-1], r.publish_time, r.sequence)
        w.copy(r)
    w.finish()
    r = commap("info", str(cut), "--json")
    assert r.returncode == 3, r.stderr
    probs = json.loads(r.stdout)["problems"]
    assert [(p["key"], p["tick"], p["left_out"]) for p in probs] == [
        (_key("path"), 5, True),
        (_key("path"), 5, False),
    ]
    assert "undecodable bytes" in probs[0]["what"] and "no Path recorded" in probs[1]["what"]
    assert f"{_key('path')}, tick 5: a Move but no Path recorded; not in the recording" in r.stderr
    got, want = json.loads(r.stdout), info(rec)
    assert got["reached"] and got["steps"] == want.steps and got["cost"] == want.cost
    assert got["paths"] == want.paths - 1 and got["abstractions"] == want.abstractions
    v = commap("replay", str(cut), "--verify")
    assert v.returncode == 3
    assert "DIVERGED at tick 5, path (no such message recorded): expected nothing" in v.stderr


def test_filter_copies_and_names_the_bad_messages(files: dict[str, Path]) -> None:
    for name, code in (("clean", 0), ("bad", 3)):
        out = files["tmp"] / f"filtered-{name}.mcap"
        r = commap("filter", str(files[name]), str(out), "--force")
        assert r.returncode == code and out.exists(), r.stdout + r.stderr
        assert "kept " in r.stdout
        if name == "bad":
            _check_problem_lines(r.stderr, "filter", files["bad"])
            copy = commap("cat", str(out))  # the copy holds the same messages, read alike
            assert copy.returncode == 3 and "read with 5 problems" in copy.stderr
        else:
            assert r.stderr == ""
