"""recover, export (Foxglove views against the published JSON Schemas) and render."""

from __future__ import annotations

import base64
import io
import json
import subprocess
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from PIL import Image

from tools.recording.foxglove import (
    BITS,
    POSES,
    PUBLISHED,
    SCHEMA_FILES,
    TOPICS,
    export,
    schema,
)
from tools.recording.mcapio import scan
from tools.recording.model import RecordingError, open_recording
from tools.recording.recover import recover
from tools.recording.render import render
from world.episode import Episode

from .js_tools import JS, node_ready
from .recording_helpers import make_recording, small_scenario
from .test_recording_tools import commap

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Episode]:
    tmp = tmp_path_factory.mktemp("files")
    ep, _ = make_recording(tmp / "run.mcap", small_scenario(tmp))
    return tmp / "run.mcap", ep


def stream_count(path: Path) -> int:
    """Messages the standard streaming reader gets before the file's end or its first cut."""
    n = 0
    try:
        with open(path, "rb") as fh:
            for rec in StreamReader(fh).records:
                n += type(rec).__name__ == "Message"
    except Exception:  # a truncated file: the reader stops with one of several errors
        pass
    return n


# ---- recover ------------------------------------------------------------------------------------


def test_recover_a_complete_file_loses_nothing(
    recorded: tuple[Path, Episode], tmp_path: Path
) -> None:
    path, _ = recorded
    r = commap("recover", str(path), str(tmp_path / "copy.mcap"))
    assert r.returncode == 0, r.stderr
    assert "nothing lost" in r.stdout
    with open(tmp_path / "copy.mcap", "rb") as fh:
        got = [(c.topic, m.data) for _, c, m in make_reader(fh).iter_messages(log_time_order=False)]
    with open(path, "rb") as fh:
        want = [
            (c.topic, m.data) for _, c, m in make_reader(fh).iter_messages(log_time_order=False)
        ]
    assert got == want


def test_recover_at_every_cut(recorded: tuple[Path, Episode], tmp_path: Path) -> None:
    """Cut the file anywhere: every message before the cut comes back, in an indexed file."""
    path, _ = recorded
    data = path.read_bytes()
    cuts = sorted(
        {len(data) // 2, len(data) - 1, len(data) - 30, 200, 8 + 9 + 5}
        | set(range(300, len(data), max(1, len(data) // 23)))
    )
    header_end = 8 + 9 + int.from_bytes(data[9:17], "little")
    for cut in cuts:
        broken, fixed = tmp_path / "broken.mcap", tmp_path / "fixed.mcap"
        broken.write_bytes(data[:cut])
        if cut < header_end:
            with pytest.raises(RecordingError, match="nothing to recover"):
                recover(broken, fixed)
            continue
        res = recover(broken, fixed, overwrite=True)
        sc = scan(broken)
        cut_in_data = sc.readable_bytes < cut and not sc.data_complete
        assert res.exit_code == (3 if cut_in_data else 0) and bool(res.lost) == cut_in_data, cut
        assert res.messages >= stream_count(broken), cut
        with open(fixed, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            assert summary is not None and summary.statistics.message_count == res.messages
            assert sum(1 for _ in reader.iter_messages()) == res.messages
        with open(path, "rb") as fh:  # the same messages as the original's first ones
            orig = [m.data for _, _, m in make_reader(fh).iter_messages(log_time_order=False)]
        with open(fixed, "rb") as fh:
            back = [m.data for _, _, m in make_reader(fh).iter_messages(log_time_order=False)]
        assert back == orig[: len(back)]


def test_recover_exit_codes(recorded: tuple[Path, Episode], tmp_path: Path) -> None:
    path, _ = recorded
    (tmp_path / "cut.mcap").write_bytes(path.read_bytes()[:5000])
    r = commap("recover", str(tmp_path / "cut.mcap"), str(tmp_path / "out.mcap"))
    assert r.returncode == 3 and "recovered" in r.stdout and "cut off" in r.stdout
    (tmp_path / "junk.mcap").write_bytes(b"\x00" * 100)
    r = commap("recover", str(tmp_path / "junk.mcap"), str(tmp_path / "out2.mcap"))
    assert r.returncode == 1 and "nothing to recover" in r.stderr
    r = commap("recover", str(path), str(path))
    assert r.returncode == 64 and "this command's input" in r.stderr
    (tmp_path / "whole.mcap").write_bytes(path.read_bytes()[: scan(path).chunks[-1].offset])
    r = commap("recover", str(tmp_path / "whole.mcap"), str(tmp_path / "out3.mcap"))
    assert r.returncode == 0 and "lacked only its summary" in r.stdout, r.stdout + r.stderr
    r = commap("recover", str(tmp_path / "whole.mcap"), str(tmp_path / "out3.mcap"))
    assert r.returncode == 64 and "exists" in r.stderr and "--force" in r.stderr


def test_a_recovered_run_still_verifies(recorded: tuple[Path, Episode], tmp_path: Path) -> None:
    path, ep = recorded
    data = path.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) * 2 // 3])
    recover(tmp_path / "cut.mcap", tmp_path / "fixed.mcap")
    r = commap("replay", str(tmp_path / "fixed.mcap"), "--verify")
    assert r.returncode == 0, r.stderr
    assert "verified" in r.stdout and "not finished" in r.stdout


# ---- Foxglove ----------------------------------------------------------------------------------


def test_packaged_schemas_are_the_published_ones() -> None:
    """The shipped foxglove.* schemas are @foxglove/schemas' own (the version the lock pins)."""
    why = node_ready()
    if why:
        pytest.skip(why)
    r = subprocess.run(
        ["node", str(JS / "foxglove_schemas.mjs")], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 0, r.stderr
    published = json.loads(r.stdout)
    for name in PUBLISHED:
        mine = json.loads(schema(name))
        assert mine == published[name.removeprefix("foxglove.")]
        assert mine["title"] == name and mine["required"]  # 2.x: every field is required
    assert json.loads(schema(BITS))["title"] == BITS


def test_export_views_validate_against_the_schemas(
    recorded: tuple[Path, Episode], tmp_path: Path
) -> None:
    path, ep = recorded
    out = tmp_path / "viz.mcap"
    r = commap("export", str(path), str(out))
    assert r.returncode == 0, r.stderr
    counts: dict[str, int] = {}
    with open(out, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes  # indexed: a viewer can seek
        names = {s.name for s in summary.schemas.values()}
        assert names == set(SCHEMA_FILES)
        for s in summary.schemas.values():
            assert s.encoding == "jsonschema" and json.loads(s.data)["title"] == s.name
        validators = {n: jsonschema.Draft7Validator(json.loads(schema(n))) for n in names}
        for sch, ch, msg in reader.iter_messages():
            if sch is None:
                continue
            assert ch.message_encoding == "json" and sch.name == TOPICS[ch.topic]
            validators[sch.name].validate(json.loads(msg.data))
            counts[ch.topic] = counts.get(ch.topic, 0) + 1
    assert counts["/viz/estimate"] == counts["/viz/trail"] == counts["/viz/plan"] == ep.steps
    assert counts["/viz/robots"] == counts["/viz/bits"] == ep.steps
    with open(out, "rb") as fh:
        bits = [
            json.loads(m.data) for _, _, m in make_reader(fh).iter_messages(topics=["/viz/bits"])
        ]
    assert [b["theta"] for b in bits if b["theta"] >= 0] == ep.thetas
    assert bits[-1]["bits"] == ep.paper_bits and bits[-1]["steps"] == ep.steps
    assert bits[-1]["cost"] == pytest.approx(ep.cost)
    assert counts["/viz/true_map"] == 1 and counts["/viz/supporter"] == ep.messages
    assert open_recording(out).messages[0].topic.startswith("commap/")  # still a recording


def test_validation_would_catch_a_bad_view() -> None:
    v = jsonschema.Draft7Validator(json.loads(schema(POSES)))
    with pytest.raises(jsonschema.ValidationError):
        v.validate(
            {
                "timestamp": {"sec": 0, "nsec": 0},
                "frame_id": "map",
                "poses": [{"position": {"x": 0, "y": 0}}],
            }
        )


def test_true_map_grid_is_the_truth(recorded: tuple[Path, Episode], tmp_path: Path) -> None:
    path, _ = recorded
    export(open_recording(path), tmp_path / "viz.mcap")
    with open(tmp_path / "viz.mcap", "rb") as fh:
        doc = next(
            json.loads(m.data)
            for _, _, m in make_reader(fh).iter_messages(topics=["/viz/true_map"])
        )
    truth = open_recording(path).truth
    cells = np.frombuffer(
        base64.b64decode(doc["data"]),
        dtype=[
            ("occupancy", "<f4"),
            ("red", "u1"),
            ("green", "u1"),
            ("blue", "u1"),
            ("alpha", "u1"),
        ],
    )
    assert doc["column_count"] == truth.shape[1] and doc["row_stride"] == 8 * truth.shape[1]
    grid = cells["occupancy"].reshape(truth.shape)[::-1]  # data start at the bottom row
    assert np.allclose(grid, truth, atol=1e-6)
    assert (cells["red"].reshape(truth.shape)[::-1][truth == 1.0] == 0).all()  # blocked = black


# ---- render ------------------------------------------------------------------------------------


def test_render_one_tick_and_a_gif(recorded: tuple[Path, Episode], tmp_path: Path) -> None:
    path, ep = recorded
    rec = open_recording(path)
    res = render(rec, tmp_path / "img", tick=5, gif=True, dpi=50)
    assert [p.name for p in res.pngs] == ["t1-tick0005.png"]
    with Image.open(res.pngs[0]) as im:
        assert im.size[0] > 400 and im.size[1] > 200
        px = np.asarray(im.convert("RGB"))
        assert (px == [255, 255, 255]).all(axis=2).mean() < 0.9  # not a blank page
    assert res.gif is not None
    with Image.open(res.gif) as gif:
        assert gif.n_frames == ep.steps


def test_render_every_tick_and_bad_tick(recorded: tuple[Path, Episode], tmp_path: Path) -> None:
    path, ep = recorded
    rec = open_recording(path)
    with pytest.raises(RecordingError, match="outside the recorded ticks"):
        render(rec, tmp_path / "x", tick=ep.steps)
    r = commap("render", str(path), "--out", str(tmp_path / "all"), "--dpi", "40")
    assert r.returncode == 0, r.stderr
    pngs = sorted((tmp_path / "all").glob("*.png"))
    assert len(pngs) == ep.steps
    first, last = (np.asarray(Image.open(p).convert("L")) for p in (pngs[0], pngs[-1]))
    assert first.shape == last.shape and (first != last).any()  # the run moves


def test_scan_reports_where_it_stopped(recorded: tuple[Path, Episode], tmp_path: Path) -> None:
    path, _ = recorded
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:3000])
    sc = scan(cut)
    assert not sc.complete and sc.stop is not None and "cut off" in sc.stop
    assert sc.readable_bytes <= 3000 and io.BytesIO(path.read_bytes()).read(8) == b"\x89MCAP0\r\n"


def test_the_shipped_foxglove_layout_is_current_and_shows_our_topics() -> None:
    """docs/foxglove/commap-layout.json is what tools.recording.layout builds with Foxglove's own
    layout types, and every topic and plotted field it names is one the views carry."""
    from tools.recording.layout import layout_json

    shipped = json.loads((ROOT / "docs" / "foxglove" / "commap-layout.json").read_text())
    assert shipped == json.loads(layout_json())
    panels, stack = [], [shipped["content"]]
    while stack:
        node = stack.pop()
        if node.get("type") == "panel":
            panels.append(node)
        stack += [item["content"] for item in node.get("items", [])]
    assert sorted(p["panelType"] for p in panels) == ["Plot", "ThreeDee", "ThreeDee"]
    shown = {t for p in panels if p["panelType"] == "ThreeDee" for t in p["config"]["topics"]}
    assert shown == set(TOPICS) - {"/viz/bits"}  # every map-like view is drawn somewhere
    (plot,) = (p for p in panels if p["panelType"] == "Plot")
    fields = json.loads(schema(BITS))["properties"]
    for series in plot["config"]["paths"]:
        topic, _, field = series["value"].partition(".")
        assert topic == "/viz/bits" and field in fields, series
