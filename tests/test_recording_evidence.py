"""A recording is evidence (issue 25): one message edited and the file re-sealed with valid CRCs
passes every byte-level check, and `doctor` and `replay --verify` must still fail, naming the
message, the tick and the field."""

from __future__ import annotations

import dataclasses
import io
import json
from collections.abc import Callable
from pathlib import Path

import msgpack
import numpy as np
import pytest
from mcap.records import Attachment, Message, Metadata

from protocol import control
from tools.recording.doctor import diagnose
from tools.recording.mcapio import RecordWriter, scan
from tools.recording.model import open_recording
from tools.recording.replay import verify

from .recording_helpers import make_recording, small_scenario
from .test_recording_tools import commap

Edit = Callable[[int, str, bytes], bytes]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("evidence")
    make_recording(tmp / "run.mcap", small_scenario(tmp))
    return tmp / "run.mcap"


def reseal(
    src: Path,
    dst: Path,
    edit: Edit = lambda i, topic, data: data,
    meta: Callable[[str, dict[str, str]], dict[str, str]] = lambda name, d: d,
    attachment: Callable[[bytes], bytes] = lambda data: data,
) -> Path:
    """Copy ``src`` with the writer commap uses (chunked, zstd, every CRC), editing messages."""
    sc = scan(src)
    topics: dict[int, str] = {}
    w = RecordWriter(dst, sc.header)
    n = 0
    for loc in sc.records[1:]:
        r = loc.record
        if hasattr(r, "topic") and hasattr(r, "message_encoding"):
            topics[r.id] = r.topic
        if isinstance(r, Message):
            r = dataclasses.replace(r, data=edit(n, topics[r.channel_id], r.data))
            n += 1
        elif isinstance(r, Metadata):
            r = dataclasses.replace(r, metadata=meta(r.name, dict(r.metadata)))
        elif isinstance(r, Attachment):
            r = dataclasses.replace(r, data=attachment(r.data))
        w.copy(r)
    w.finish()
    fresh = scan(dst)
    assert fresh.complete and not fresh.problems and not fresh.notes  # every CRC valid
    return dst


def _edit_doc(kind: str, change: Callable[[dict], None], nth: int = 0) -> Edit:
    """Change the ``nth`` msgpack message whose ``t`` is ``kind``."""
    seen = [0]

    def edit(i: int, topic: str, data: bytes) -> bytes:
        if "/hello/" in topic or topic.endswith(("/path", "/abstraction")):
            return data
        doc = msgpack.unpackb(data)
        if doc.get("t") != kind:
            return data
        seen[0] += 1
        if seen[0] - 1 != nth:
            return data
        change(doc)
        return msgpack.packb(doc, use_bin_type=True)

    return edit


def test_the_untouched_recording_resealed_is_whole(recorded: Path, tmp_path: Path) -> None:
    d = diagnose(reseal(recorded, tmp_path / "same.mcap"))
    assert d.ok, d.problems
    v = verify(open_recording(tmp_path / "same.mcap"))
    assert v.ok and not v.contradictions


def test_an_end_whose_cost_was_changed_is_named(recorded: Path, tmp_path: Path) -> None:
    end = next(
        control.decode(m.data) for m in open_recording(recorded).messages if m.suffix == "end"
    )
    assert isinstance(end, control.End)
    forged = round(end.cost - 0.0624, 4)  # the probe's 3.0999 -> 3.0375

    def cheaper(doc: dict) -> None:
        doc["cost"] = forged

    bad = reseal(recorded, tmp_path / "end.mcap", _edit_doc("end", cheaper))
    d = diagnose(bad)
    lines = [p for p in d.problems if "end.cost" in p]
    assert len(lines) == 1, d.problems
    assert f"tick {end.tick}" in lines[0] and "/end" in lines[0] and "message #" in lines[0]
    assert f"end.cost: {forged!r}, but the recorded Moves on the attached true map cost" in lines[0]
    assert repr(end.cost) in lines[0]
    r = commap("doctor", str(bad))
    assert r.returncode == 3 and "end.cost" in r.stdout, r.stdout + r.stderr
    r = commap("replay", str(bad), "--verify")
    assert r.returncode == 3 and "end.cost" in r.stderr and "not evidence" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_a_sense_window_whose_values_were_changed_is_named(recorded: Path, tmp_path: Path) -> None:
    def brighter(doc: dict) -> None:  # tick 5's Seeker window: a wall made a little lighter
        j = max(range(len(doc["values"])), key=lambda k: doc["values"][k])
        doc["values"][j] = round(doc["values"][j] * 0.9, 6)
        doc["j"] = j

    hit: dict[str, int] = {}

    def edit(i: int, topic: str, data: bytes) -> bytes:
        if not topic.endswith("/sense/seeker"):
            return data
        doc = msgpack.unpackb(data)
        if doc["tick"] != 5:
            return data
        brighter(doc)
        hit["j"] = doc.pop("j")
        return msgpack.packb(doc, use_bin_type=True)

    bad = reseal(recorded, tmp_path / "sense.mcap", edit)
    d = diagnose(bad)
    lines = [p for p in d.problems if "sense.values" in p]
    assert len(lines) == 1, d.problems
    assert "/sense/seeker, tick 5" in lines[0] and f"sense.values[{hit['j']}]" in lines[0]
    assert "but the attached true map's cell" in lines[0]
    r = commap("replay", str(bad), "--verify")
    assert r.returncode == 3 and f"sense.values[{hit['j']}]" in r.stderr, r.stderr


def test_a_renamed_report_counter_is_named(recorded: Path, tmp_path: Path) -> None:
    def renamed(doc: dict) -> None:
        doc["tcp"]["bytes_sant"] = doc["tcp"].pop("bytes_sent")

    bad = reseal(recorded, tmp_path / "report.mcap", _edit_doc("report", renamed))
    d = diagnose(bad)
    named = [p for p in d.problems if "report.tcp['bytes_sant']" in p]
    assert len(named) == 1 and "/report/" in named[0] and "not a counter" in named[0], d.problems
    assert any("lacks bytes_sent" in p for p in d.problems)
    # the writer's summary still holds the true name: that line names the key too
    assert any("metadata 'summary'" in p and "bytes_sent" in p for p in d.problems)
    r = commap("replay", str(bad), "--verify")
    assert r.returncode == 3 and "bytes_sant" in r.stderr


def test_counters_below_the_recorded_traffic_are_named(recorded: Path, tmp_path: Path) -> None:
    def tiny(doc: dict) -> None:
        doc["tcp"]["bytes_received"] = 10

    d = diagnose(reseal(recorded, tmp_path / "low.mcap", _edit_doc("report", tiny)))
    assert any(
        "report.tcp['bytes_received']: 10, but the" in p and "B of recorded payloads" in p
        for p in d.problems
    ), d.problems


def test_a_summary_figure_that_was_changed_is_named_by_key(recorded: Path, tmp_path: Path) -> None:
    def meta(name: str, d: dict[str, str]) -> dict[str, str]:
        if name == "summary":
            d["paper_bits"] = str(int(d["paper_bits"]) - 100)
        return d

    d = diagnose(reseal(recorded, tmp_path / "meta.mcap", meta=meta))
    lines = [p for p in d.problems if "metadata 'summary': paper_bits" in p]
    assert len(lines) == 1 and "but the recording gives" in lines[0], d.problems


# ---- recover never re-seals a damaged record ---------------------------------------------------


def _attachment_offset(path: Path) -> int:
    sc = scan(path)
    return next(loc.offset for loc in sc.records if isinstance(loc.record, Attachment))


def test_recover_leaves_a_damaged_attachment_out_and_says_so(
    recorded: Path, tmp_path: Path
) -> None:
    data = bytearray(recorded.read_bytes())
    at = _attachment_offset(recorded)
    data[at + 300] ^= 0x01  # one value of the true map, inside the .npy payload
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    out = tmp_path / "fixed.mcap"
    r = commap("recover", str(bad), str(out))
    assert r.returncode == 3, r.stdout + r.stderr
    assert f"lost: attachment 'truth.npy' at byte {at}: CRC mismatch" in r.stdout
    assert "it is left out" in r.stdout
    fixed = scan(out)
    assert fixed.complete and not fixed.problems  # a whole MCAP file ...
    assert not fixed.of(Attachment)  # ... without the damaged record
    note = next(m for m in fixed.of(Metadata) if m.name == "recovered")
    assert "truth.npy" in note.metadata["damaged"]
    r = commap("doctor", str(out))  # never called whole
    assert r.returncode == 3, r.stdout
    assert "recovered from a damaged file (bad.mcap)" in r.stdout
    assert "no attachment truth.npy" in r.stdout
    r = commap("info", str(out))
    assert r.returncode == 1 and "no attachment truth.npy" in r.stderr


def test_a_damaged_data_section_is_carried_into_the_recovered_file(
    recorded: Path, tmp_path: Path
) -> None:
    sc = scan(recorded)
    meta = next(loc.offset for loc in sc.records if isinstance(loc.record, Metadata))
    data = bytearray(recorded.read_bytes())
    # a character of the scenario JSON in the 'commap' metadata: covered only by the data CRC
    j = data.index(b'"name"', meta)
    data[j + 1] = ord("N")
    bad = tmp_path / "meta.mcap"
    bad.write_bytes(bytes(data))
    r = commap("recover", str(bad), str(tmp_path / "fixed.mcap"))
    assert r.returncode == 3 and "data section" in r.stdout, r.stdout
    r = commap("doctor", str(tmp_path / "fixed.mcap"))
    assert r.returncode == 3 and "recovered from a damaged file" in r.stdout
    assert "data section" in r.stdout


def test_a_record_that_does_not_parse_is_left_out_and_the_rest_is_read(
    recorded: Path, tmp_path: Path
) -> None:
    """A flipped bit makes the 'commap' metadata invalid UTF-8: that record is left out, and
    every message after it is still read, recovered and counted (before, reading stopped there
    and recover saved 0 of 244 messages)."""
    sc = scan(recorded)
    meta = next(loc.offset for loc in sc.records if isinstance(loc.record, Metadata))
    data = bytearray(recorded.read_bytes())
    data[data.index(b'"name"', meta) + 1] = 0xFF  # not UTF-8
    bad = tmp_path / "meta.mcap"
    bad.write_bytes(bytes(data))
    damaged = scan(bad)
    assert damaged.complete and damaged.stop is None
    assert f"the metadata record at byte {meta} " in damaged.problems[0]
    assert "does not parse: UnicodeDecodeError: " in damaged.problems[0]
    assert damaged.problems[0].endswith("; it is left out")
    assert len(damaged.of(Message)) == len(sc.of(Message))
    r = commap("recover", str(bad), str(tmp_path / "fixed.mcap"))
    assert r.returncode == 3, r.stdout + r.stderr
    assert r.stdout.startswith(f"recovered {len(sc.of(Message))} messages ")
    assert "lost: the metadata record at byte" in r.stdout
    r = commap("doctor", str(tmp_path / "fixed.mcap"))
    assert r.returncode == 3 and "recovered from a damaged file" in r.stdout
    assert "its 'commap' metadata record (run id, scenario) is missing (left out by recover" in (
        r.stdout
    )


def test_a_corrupted_string_is_quoted_as_a_short_excerpt(recorded: Path, tmp_path: Path) -> None:
    def meta(name: str, d: dict[str, str]) -> dict[str, str]:
        if name == "summary":
            d["paper_bits"] = "\x00\xff" * 2500  # 5 KB of what a flipped bit can make
        return d

    bad = reseal(recorded, tmp_path / "long.mcap", meta=meta)
    for cmd in (("doctor", str(bad)), ("replay", str(bad), "--verify")):
        r = commap(*cmd)
        assert r.returncode == 3
        lines = (r.stdout + r.stderr).replace(str(tmp_path), "TMP").splitlines()
        assert any("paper_bits" in line for line in lines)
        assert max(len(line) for line in lines) < 400, max(lines, key=len)


def test_a_flipped_bit_in_a_recorded_string_gives_short_lines(
    recorded: Path, tmp_path: Path
) -> None:
    sc = scan(recorded)
    meta = next(loc.offset for loc in sc.records if isinstance(loc.record, Metadata))
    data = bytearray(recorded.read_bytes())
    data[data.index(b'"name"', meta) + 1] |= 0x80  # the scenario JSON is no longer UTF-8
    bad = tmp_path / "utf.mcap"
    bad.write_bytes(bytes(data))
    for cmd in ("doctor", "info", "recover"):
        args = [cmd, str(bad)] + ([str(tmp_path / "out.mcap")] if cmd == "recover" else [])
        r = commap(*args)
        assert r.returncode in (1, 3) and "Traceback" not in r.stderr
        # the file names are the test's temporary paths, whose length is the machine's
        lines = (r.stdout + r.stderr).replace(str(tmp_path), "TMP").splitlines()
        assert lines and max(len(line) for line in lines) < 400, max(lines, key=len)[:300]


def test_a_true_map_unlike_the_scenarios_generator_is_named(recorded: Path, tmp_path: Path) -> None:
    def far_corner(data: bytes) -> bytes:  # a cell no robot ever sensed, made a little lighter
        x = np.load(io.BytesIO(data))
        x[-1, -1] = x[-1, -1] * 0.5
        buf = io.BytesIO()
        np.save(buf, x)
        return buf.getvalue()

    d = diagnose(reseal(recorded, tmp_path / "truth.mcap", attachment=far_corner))
    lines = [p for p in d.problems if "attachment truth.npy" in p]
    assert len(lines) == 1, d.problems
    assert (
        "values: 1 cells differ from the maze map of seed 3 the recorded scenario makes" in lines[0]
    )


def test_a_hello_unlike_the_recorded_scenario_is_named(recorded: Path, tmp_path: Path) -> None:
    def meta(name: str, d: dict[str, str]) -> dict[str, str]:
        if name == "commap":
            doc = json.loads(d["scenario"])
            doc["sigma"] = 2.5
            d["scenario"] = json.dumps(doc)
        return d

    d = diagnose(reseal(recorded, tmp_path / "hello.mcap", meta=meta))
    lines = [p for p in d.problems if "config.sigma" in p]
    assert len(lines) == 1 and "/hello/" in lines[0], d.problems
    assert "config.sigma: 3.33, but the recorded scenario says 2.5" in lines[0]
