"""Recordings that every MCAP reader reads and whose damage is always seen: chunks, CRCs, doctor,
filter, refusing to overwrite, and Foxglove's own TypeScript reader (@mcap/core)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Message

from tools.recording.doctor import diagnose
from tools.recording.foxglove import SCHEMA_FILES, schema
from tools.recording.grouping import ticks
from tools.recording.mcapio import MAGIC, scan
from tools.recording.model import RecordingError, open_recording
from tools.recording.recover import recover
from world.episode import Episode

from .recording_helpers import make_recording, small_scenario
from .test_recording_tools import commap

JS = Path(__file__).parent / "js"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Episode]:
    tmp = tmp_path_factory.mktemp("integrity")
    ep, _ = make_recording(tmp / "run.mcap", small_scenario(tmp))
    return tmp / "run.mcap", ep


def flipped(src: Path, dst: Path, pos: int) -> Path:
    data = bytearray(src.read_bytes())
    data[pos] ^= 0x10
    dst.write_bytes(bytes(data))
    return dst


def test_live_recordings_are_chunked_compressed_and_checked(recorded: tuple[Path, Episode]) -> None:
    path, ep = recorded
    sc = scan(path)
    assert sc.complete and not sc.problems and not sc.notes, sc.problems + sc.notes
    assert len(sc.chunks) >= 2 and {c.compression for c in sc.chunks} == {"zstd"}
    assert sum(c.compressed for c in sc.chunks) < sum(c.uncompressed for c in sc.chunks)
    # every chunk, the attachment, the data section and the summary: all CRCs present and right
    assert sc.crcs_checked == len(sc.chunks) + 3
    with open(path, "rb") as fh:  # the python indexed reader sees every message
        n = sum(1 for _ in make_reader(fh).iter_messages())
    assert n == sum(c.messages for c in sc.chunks) == len(open_recording(path).messages)


def test_doctor_passes_a_whole_recording(recorded: tuple[Path, Episode]) -> None:
    r = commap("doctor", str(recorded[0]))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "OK" in r.stdout and "CRCs match" in r.stdout


def _offsets(path: Path) -> dict[str, int]:
    sc = scan(path)
    att = next(loc.offset for loc in sc.records if isinstance(loc.record, Attachment))
    assert sc.footer is not None
    return {
        "chunk at byte": sc.chunks[1].offset + 60,  # a message payload, compressed
        "attachment 'truth.npy'": att + 200,  # the true map
        "summary section": sc.footer.summary_start + 20,
    }


@pytest.mark.parametrize("where", ["chunk at byte", "attachment 'truth.npy'", "summary section"])
def test_a_flipped_bit_is_named_by_doctor_and_refused_by_info(
    where: str, recorded: tuple[Path, Episode], tmp_path: Path
) -> None:
    path, _ = recorded
    bad = flipped(path, tmp_path / "bad.mcap", _offsets(path)[where])
    r = commap("doctor", str(bad))
    assert r.returncode == 3 and where in r.stdout and "CRC mismatch" in r.stdout, r.stdout
    assert "Traceback" not in r.stderr
    r = commap("info", str(bad))  # no figure printed as if it were right
    assert r.returncode == 1 and r.stdout == "" and "damaged" in r.stderr and where in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = commap("replay", str(bad), "--verify")
    assert r.returncode == 1 and "damaged" in r.stderr
    r = commap("cat", str(bad), "--raw")  # the raw view still reads it, saying so
    assert "damaged" in r.stderr


def test_every_sampled_bit_flip_is_seen(recorded: tuple[Path, Episode], tmp_path: Path) -> None:
    path, _ = recorded
    size = path.stat().st_size
    missed = []
    for pos in range(3, size, max(1, size // 60)):
        d = diagnose(flipped(path, tmp_path / "f.mcap", pos))
        if d.ok:
            missed.append(pos)
    assert not missed


def _messages(path: Path, chunk: int | None = None) -> set[tuple[str, int, int, bytes]]:
    """Every message of ``path`` (of the chunk at byte ``chunk``) as (topic, sequence, log
    time, bytes): channel ids may differ between a file and its recovered copy."""
    sc = scan(path)
    topics = {c.id: c.topic for c in sc.of(Channel)}
    return {
        (topics[m.channel_id], m.sequence, m.log_time, m.data)
        for loc in sc.records
        if isinstance(m := loc.record, Message) and chunk in (None, loc.offset)
    }


def test_recover_after_any_sampled_bit_flip_keeps_what_is_sound_and_says_what_is_not(
    recorded: tuple[Path, Episode], tmp_path: Path
) -> None:
    """Every 1/60 of the file: recover keeps only messages as they were, says so when it
    keeps fewer, and its output is called whole only when it has every message (the flip was
    in the summary section, which recover rebuilds, or in an index)."""
    path, _ = recorded
    size = path.stat().st_size
    ref = _messages(path)
    for pos in range(len(MAGIC), size, max(1, size // 60)):  # a bad magic is no MCAP file
        bad = flipped(path, tmp_path / "f.mcap", pos)
        try:
            r = recover(bad, tmp_path / "r.mcap", overwrite=True)
        except RecordingError as exn:  # the header itself: nothing can be attributed
            assert "the first record is not the MCAP header" in str(exn), pos
            continue
        got = _messages(tmp_path / "r.mcap")
        assert got <= ref, pos  # nothing changed or invented
        if len(got) < len(ref):
            assert r.lost, (pos, "messages were lost and recover said nothing")
        if diagnose(tmp_path / "r.mcap").ok:  # whole: every message is there
            assert got == ref, pos


def test_a_chunk_whose_fields_overrun_its_length_is_left_out_not_swallowing_the_rest(
    recorded: tuple[Path, Episode], tmp_path: Path
) -> None:
    """A flipped bit in a chunk's own records-length field (inside the record, not its header)
    made mcap read the chunk on past its end, over every record after it: the messages of the
    later chunks vanished and recover said nothing was lost. The chunk is left out instead."""
    path, _ = recorded
    first = scan(path).chunks[0].offset
    data = bytearray(path.read_bytes())
    # opcode, length, start and end times, uncompressed size and CRC, "zstd": then its length
    field = first + 1 + 8 + 8 + 8 + 8 + 4 + (4 + len("zstd"))
    data[field + 2] ^= 0x01  # 64 KiB more than the chunk holds
    bad = tmp_path / "overrun.mcap"
    bad.write_bytes(bytes(data))
    sc = scan(bad)
    assert sc.problems[0] == (
        f"the chunk record at byte {first} ({_declared(data, first)} B) does not parse: its "
        "fields run past its declared length; it is left out"
    )
    r = recover(bad, tmp_path / "r.mcap")
    assert r.lost and r.lost[0] == sc.problems[0]
    later = {m for m in _messages(path) if m not in _messages(path, chunk=first)}
    assert later and later <= _messages(tmp_path / "r.mcap")  # the later chunks are all kept


def _declared(data: bytearray, at: int) -> int:
    return int.from_bytes(data[at + 1 : at + 9], "little")


def test_trailing_bytes_are_a_problem(recorded: tuple[Path, Episode], tmp_path: Path) -> None:
    bad = tmp_path / "long.mcap"
    bad.write_bytes(recorded[0].read_bytes() + b"\x00" * 37)
    d = diagnose(bad)
    assert not d.ok and any("37 trailing bytes" in p for p in d.problems)


def test_an_unchecked_file_fails_doctor_but_opens(
    recorded: tuple[Path, Episode], tmp_path: Path
) -> None:
    """A file written without CRCs (old recordings): the tools read it, doctor and info say so."""
    from .recording_helpers import rewrite

    old = tmp_path / "old.mcap"
    rewrite(recorded[0], old)  # unchunked, no data CRC
    d = diagnose(old)
    assert not d.ok and any("has no CRC" in p for p in d.problems)
    r = commap("info", str(old))
    assert r.returncode == 0 and "WARNING" in r.stdout and "warning" in r.stderr


def test_outputs_are_never_overwritten(recorded: tuple[Path, Episode], tmp_path: Path) -> None:
    path, _ = recorded
    copy = tmp_path / "copy.mcap"
    shutil.copy(path, copy)
    before = copy.read_bytes()
    r = commap("export", str(copy), str(copy))
    assert r.returncode == 64 and "input" in r.stderr and copy.read_bytes() == before
    out = tmp_path / "out.mcap"
    out.write_bytes(b"keep me")
    r = commap("export", str(copy), str(out))
    assert r.returncode == 64 and "--force" in r.stderr and out.read_bytes() == b"keep me"
    r = commap("filter", str(copy), str(out), "--ticks", "0:3")
    assert r.returncode == 64 and out.read_bytes() == b"keep me"
    r = commap("export", str(copy), str(out), "--force")
    assert r.returncode == 0, r.stderr
    assert diagnose(out).ok, diagnose(out).problems  # compressed, whole, every CRC right
    # zstd: views are cheap to store; each schema is stored twice (data section and summary)
    schemas = sum(len(schema(n)) for n in SCHEMA_FILES)
    assert out.stat().st_size < 4 * path.stat().st_size + 2 * schemas


def test_filter_keeps_whole_ticks_that_still_verify(
    recorded: tuple[Path, Episode], tmp_path: Path
) -> None:
    path, _ = recorded
    out = tmp_path / "first.mcap"
    r = commap("filter", str(path), str(out), "--ticks", "0:10")
    assert r.returncode == 0, r.stderr
    rec = open_recording(out)
    assert len(ticks(rec).ticks) == 10 and rec.summary is None
    r = commap("replay", str(out), "--verify")
    assert r.returncode == 0 and "verified 10 ticks" in r.stdout, r.stdout + r.stderr
    moves = tmp_path / "moves.mcap"
    r = commap("filter", str(path), str(moves), "--topics", "move", "hello/*")
    assert r.returncode == 0, r.stderr
    kinds = {m.suffix.split("/")[0] for m in open_recording(moves).messages}
    assert kinds == {"move", "hello"}
    r = commap("cat", str(path), "--ticks", "3:5")
    docs = [json.loads(line) for line in r.stdout.splitlines()]
    assert docs and {d["tick"] for d in docs} == {3, 4}
    r = commap("cat", str(path), "--ticks", "5:3")
    assert r.returncode == 64 and "0 <= A < B" in r.stderr  # a usage error (issue 24)


def _node_ready() -> str | None:
    if shutil.which("node") is None or shutil.which("npm") is None:
        return "node and npm are not installed (CI installs them: .ci/deps)"
    if not (JS / "node_modules" / "@mcap" / "core").is_dir():
        subprocess.run(
            ["npm", "install", "--no-audit", "--no-fund", "--prefix", str(JS)],
            check=True,
            capture_output=True,
            timeout=300,
        )
    return None


def test_foxglove_typescript_reader_gets_every_message(
    recorded: tuple[Path, Episode], tmp_path: Path
) -> None:
    """@mcap/core's indexed reader, CRCs validated: live, exported and recovered recordings."""
    why = _node_ready()
    if why:
        pytest.skip(why)
    path, _ = recorded
    exported, recovered, cut = (tmp_path / n for n in ("exp.mcap", "rec.mcap", "cut.mcap"))
    assert commap("export", str(path), str(exported)).returncode == 0
    cut.write_bytes(path.read_bytes()[: path.stat().st_size * 2 // 3])
    assert commap("recover", str(cut), str(recovered)).returncode == 3
    r = subprocess.run(
        ["node", str(JS / "read_mcap.mjs"), str(path), str(exported), str(recovered)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    got = {Path(d["file"]).name: d for d in map(json.loads, r.stdout.splitlines())}
    for f in (path, exported, recovered):
        with open(f, "rb") as fh:
            want = sum(1 for _ in make_reader(fh).iter_messages())
        doc = got[f.name]
        assert doc["messages"] == doc["statistics"] == want > 0, doc
        assert doc["attachments"] == 1 and doc["chunks"] >= 1
    assert got[path.name]["messages"] == len(open_recording(path).messages)
