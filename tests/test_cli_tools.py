"""The recording tools a newcomer looks for (issue 24): cat's selections (--raw --ticks, --limit,
--start/--end), filtered copies every tool reads, render to one file, info's table and JSON,
list/get/du; and the tables that say what their rows mean."""

from __future__ import annotations

import io
import json
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from tools.cli import main
from tools.recording.model import open_recording
from world.episode import Episode

from .recording_helpers import make_recording, small_scenario


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Episode]:
    tmp = tmp_path_factory.mktemp("tools")
    ep, _ = make_recording(tmp / "run.mcap", small_scenario(tmp))
    return tmp / "run.mcap", ep


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def jsonl(text: str) -> list[dict]:
    return [json.loads(line) for line in text.splitlines()]


# ---- cat -------------------------------------------------------------------------------------


def test_cat_raw_honours_ticks_as_the_decoded_cat(recorded, capsys) -> None:
    rec, _ = recorded
    for ticks in ("3", "5:9", "90:"):
        _, out, _ = run(capsys, "cat", rec, "--ticks", ticks)
        decoded = [(d["index"], d["tick"]) for d in jsonl(out)]
        _, out, _ = run(capsys, "cat", rec, "--raw", "--ticks", ticks)
        raw = [(d["index"], d["tick"]) for d in jsonl(out)]
        assert raw == decoded and raw, ticks
    _, out, _ = run(capsys, "cat", rec, "--raw")
    assert len(jsonl(out)) == len(open_recording(rec).messages)  # no --ticks: every message


def test_cat_raw_ticks_read_a_damaged_file(recorded, tmp_path, capsys) -> None:
    rec, _ = recorded
    data = bytearray(rec.read_bytes())
    data[-200] ^= 0x10  # a bit of the summary section: a CRC fails, the messages stay
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    code, out, err = run(capsys, "cat", bad, "--raw", "--ticks", "2")
    docs = jsonl(out)
    assert code == 0 and "damaged" in err and "damaged" in docs[0]
    assert {d["tick"] for d in docs[1:]} == {2} and len(docs) > 3


def test_cat_limit_and_times(recorded, capsys) -> None:
    rec, _ = recorded
    _, out, _ = run(capsys, "cat", rec)
    every = jsonl(out)
    _, out, _ = run(capsys, "cat", rec, "--limit", "7")
    assert jsonl(out) == every[:7]
    _, out, _ = run(capsys, "cat", rec, "--raw", "--limit", "3")
    assert [d["index"] for d in jsonl(out)] == [0, 1, 2]
    times = sorted(d["log_time"] for d in every)
    lo, hi = times[len(times) // 3], times[2 * len(times) // 3]
    _, out, _ = run(capsys, "cat", rec, "--start", lo, "--end", hi)
    want = [d for d in every if lo <= d["log_time"] < hi]
    assert jsonl(out) == want and want
    iso = datetime.fromtimestamp(lo // 1000 / 1e6, UTC).isoformat()  # microseconds: the floor
    _, out, _ = run(capsys, "cat", rec, "--start", iso)
    assert {d["index"] for d in want} <= {d["index"] for d in jsonl(out)}
    rel = (hi - times[0]) / 1e9
    _, out, _ = run(capsys, "cat", rec, "--raw", "--end", f"+{rel}")
    assert [d["index"] for d in jsonl(out)] == [
        d["index"] for d in every if d["log_time"] < times[0] + round(rel * 1e9)
    ]


# ---- filter: every copy readable ---------------------------------------------------------------


@pytest.mark.parametrize("how", [["--topics", "path", "abstraction"], ["--ticks", "5:10"]])
def test_a_selection_is_read_by_every_tool(recorded, tmp_path, capsys, how) -> None:
    rec, _ = recorded
    out = tmp_path / "sel.mcap"
    code, text, _ = run(capsys, "filter", rec, out, *how)
    assert code == 0 and "a selection" in text
    source = open_recording(rec)
    code, text, err = run(capsys, "info", out)
    assert code == 0 and "never started" not in err + text and "a selection of" in text, err
    assert "problem" not in err
    code, text, _ = run(capsys, "info", out, "--json")
    i = json.loads(text)
    assert code == 0 and i["partial"] is True and "paper_bits" not in i
    assert i["selection"]["whole"] == "false" and i["messages"] == len(open_recording(out).messages)
    code, text, err = run(capsys, "cat", out)
    docs = jsonl(text)
    assert code == 0 and not err and all(d["type"] != "fault" for d in docs)
    by_index = {
        (d["topic"], d["log_time"]): d for d in jsonl(run(capsys, "cat", rec)[1])
    }  # the same message in the source
    for d in docs:
        src = by_index[(d["topic"], d["log_time"])]
        if d["type"] == "abstraction":
            assert d["fields"]["theta"] == src["fields"]["theta"] and d["fields"]["levels"] is None
        elif d["type"] in ("path", "move", "sense", "hello"):
            assert d["fields"] == src["fields"]
    assert any(d["type"] == "abstraction" for d in docs)
    code, text, _ = run(capsys, "doctor", out)
    assert code == 0 and "a selection" in text
    for argv in (
        ["replay", out, "--verify"],
        ["render", out, "--out", tmp_path / "img"],
        ["export", out, tmp_path / "ex.mcap"],
    ):
        code, text, err = run(capsys, *argv)
        assert code == 1 and err.count("\n") == 1 and "a selection of" in err, err
        assert "never started" not in err
    assert run(capsys, "filter", out, tmp_path / "again.mcap", "--ticks", "0:3")[0] == 64
    code, _, _ = run(capsys, "filter", out, tmp_path / "again.mcap", "--topics", "abstraction")
    assert code == 0 and open_recording(tmp_path / "again.mcap").partial
    assert run(capsys, "list", "chunks", out)[0] == 0
    assert run(capsys, "cat", out, "--raw")[0] == 0
    assert len(source.messages) > len(docs)


def test_a_whole_prefix_is_no_selection(recorded, tmp_path, capsys) -> None:
    rec, _ = recorded
    out = tmp_path / "first.mcap"
    code, text, _ = run(capsys, "filter", rec, out, "--ticks", "0:12")
    assert code == 0 and "a whole run from tick 0" in text
    r = open_recording(out)
    assert r.selection is not None and r.selection["whole"] == "true" and not r.partial
    code, text, _ = run(capsys, "replay", out, "--verify")
    assert code == 0 and "verified 12 ticks" in text
    code, text, _ = run(capsys, "info", out)
    assert code == 0 and "the copy ends at tick 11" in text


# ---- render to one file ------------------------------------------------------------------------


def test_render_to_one_png_or_one_gif(recorded, tmp_path, capsys) -> None:
    rec, ep = recorded
    png = tmp_path / "x.png"
    code, text, _ = run(capsys, "render", rec, "--out", png, "--tick", "4")
    assert code == 0 and png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "tick 4" in text and list(tmp_path.iterdir()) == [png]
    last = tmp_path / "last.PNG"
    code, text, _ = run(capsys, "render", rec, "--out", last)
    assert code == 0 and last.is_file() and f"tick {ep.steps - 1}" in text
    gif = tmp_path / "sub" / "all.gif"
    code, _, _ = run(capsys, "render", rec, "--out", gif)
    assert code == 0 and gif.is_file() and gif.read_bytes()[:6] == b"GIF89a"
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames == ep.steps
    assert run(capsys, "render", rec, "--out", png)[0] == 64  # it exists now
    assert run(capsys, "render", rec, "--out", png, "--force", "--tick", "1")[0] == 0


# ---- info, list, get, du -----------------------------------------------------------------------


def test_info_topics_column_fits_the_names_and_json_counts_messages(recorded, capsys) -> None:
    rec, _ = recorded
    with open(rec, "rb") as fh:
        n = sum(1 for _ in make_reader(fh).iter_messages())
    code, text, _ = run(capsys, "info", rec, "--json")
    assert code == 0 and json.loads(text)["messages"] == n
    _, text, _ = run(capsys, "info", rec)
    lines = text.splitlines()
    head = next(i for i, line in enumerate(lines) if line.strip().startswith("topic "))
    rows = lines[head : head + 1 + len(json.loads(run(capsys, "info", rec, "--json")[1])["topics"])]
    end = rows[0].index("messages") + len("messages")
    for row in rows[1:]:
        topic, count = row.split()[:2]
        assert row.index(topic) + len(topic) < row.index(count, len(topic) + 2)  # apart
        assert row.index(count, row.index(topic) + len(topic)) + len(count) == end, row
    total = next(line for line in lines if line.strip().startswith("all topics"))
    assert total.split()[2] == str(n)


def test_list_get_du_agree_with_the_file(recorded, tmp_path, capsys) -> None:
    rec, _ = recorded
    r = open_recording(rec)
    code, text, _ = run(capsys, "list", "chunks", rec, "--json")
    chunks = json.loads(text)
    assert code == 0 and len(chunks) == len(r.scan.chunks)
    assert sum(c["messages"] for c in chunks) == len(r.messages)
    code, text, _ = run(capsys, "list", "channels", rec, "--json")
    assert {c["topic"] for c in json.loads(text)} == {m.topic for m in r.messages}
    code, text, _ = run(capsys, "list", "attachments", rec)
    assert code == 0 and "truth.npy" in text and "application/x-npy" in text
    code, text, _ = run(capsys, "list", "schemas", rec)
    assert code == 0 and text.strip() == "(none)"
    out = tmp_path / "truth.npy"
    assert run(capsys, "get", "attachment", rec, "--name", "truth.npy", "-o", out)[0] == 0
    assert np.array_equal(np.load(out), r.truth)
    code, text, _ = run(capsys, "get", "metadata", rec, "-n", "commap")
    assert code == 0 and json.loads(text)["run_id"] == r.run_id
    code, text, _ = run(capsys, "du", rec, "--json")
    d = json.loads(text)
    assert sum(t["bytes"] for t in d["topics"]) == sum(len(m.data) for m in r.messages)
    assert sum(t["messages"] for t in d["topics"]) == len(r.messages)
    assert d["topics"][0]["bytes"] == max(t["bytes"] for t in d["topics"])  # largest first
    assert abs(sum(t["share"] for t in d["topics"]) - 1) < 1e-9


def test_get_attachment_to_a_pipe(recorded, capsys, monkeypatch) -> None:
    rec, _ = recorded
    buf = io.BytesIO()

    class Pipe(io.TextIOWrapper):
        def isatty(self) -> bool:
            return False

    monkeypatch.setattr("sys.stdout", Pipe(buf))
    assert main(["get", "attachment", str(rec), "-n", "truth.npy"]) == 0
    assert np.array_equal(np.load(io.BytesIO(buf.getvalue())), open_recording(rec).truth)


# ---- the tables say what their rows mean -------------------------------------------------------


def _fw(reached: int, **v: float) -> dict:
    base = {"failures": 1, "ties": 0, "neutral": 0, "r_time": 1.2, "r_oracle": 0.904}
    return {
        **base,
        "reached": reached,
        "mean_steps": 60.0,
        "paper_bits": 9,
        "payload_bytes": 2,
        **v,
    }


def test_experiment_table_has_a_legend_and_no_ratio_over_unfinished_runs() -> None:
    from tools.commands.episodes import format_table

    tb = {
        "sims": 4,
        "paper": {"columns": ["FI", "AS", "U"]},
        "frameworks": {"FI": _fw(4), "AS": _fw(4, r_bits=0.3), "U": _fw(4)},
    }
    text = format_table(tb)
    assert "what the rows mean" in text and "not runs that missed the goal" in text
    assert "4/4" in text and "0.904" in text and "-: not computed" not in text
    tb["frameworks"]["U"] = _fw(3)
    text = format_table(tb)
    row = next(line for line in text.splitlines() if line.strip().startswith("r_oracle"))
    assert row.split()[1:] == ["0.904", "0.904", "-"]  # U's own runs did not all finish
    row = next(line for line in text.splitlines() if line.strip().startswith("r_time"))
    assert row.split()[1:] == ["-", "-", "-"]  # r_time compares the whole triple
    assert "1 of 4 U runs did not reach the goal" in text and "3/4" in text


def test_suite_never_prints_a_ratio_over_an_unfinished_run() -> None:
    from tools.experiments.suite import format_suite, markdown_suite

    rows = [
        {
            "scenario": "short",
            "sims": 2,
            "seconds": 1.0,
            "frameworks": {
                "FI": _fw(0),
                "AS:paper": _fw(0, r_bits=0.5),
                "AS:guarded": _fw(0, r_bits=0.4),
                "U": _fw(0),
            },
        }
    ]
    text, md = format_suite(rows), markdown_suite(rows)
    assert "0.904" not in text and "0.904" not in md and "did not reach the goal" in text
    assert "not checked (unfinished runs)" in md and "0/2" in text


def test_the_framing_line_says_what_it_counts() -> None:
    from tools.summary import framing_messages, summary_lines

    lines = summary_lines("reached the goal in 10 steps", 1.0, 3, 30, 6, 20, 5, 60, 10, {})
    at = next(i for i, line in enumerate(lines) if "framing" in line)
    assert f"x {framing_messages(10, 3)} link crossings" in lines[at]
    assert "each message once" in lines[at + 1]


@pytest.mark.parametrize("mode,says", [("u", "two processes"), ("as", "three processes")])
def test_demo_counts_its_processes(mode, says, monkeypatch, capsys) -> None:
    monkeypatch.setattr("tools.demo.run_demo", lambda *a, **k: (0, "run summary", {}))
    assert main(["demo", "--mode", mode]) == 0
    out = capsys.readouterr().out
    assert says in out and ("three" not in out if mode == "u" else True)


def test_sweep_prints_no_ratio_over_unfinished_runs(monkeypatch, capsys) -> None:
    import tools.experiments.sweep as sweep

    def fake(scen, lambdas, sims, **kw):
        pts = [{"lambda0": 0.0, "r_bits": 0.5, "r_oracle": 0.904, "reached": 1}]
        pts.append({"lambda0": 0.01, "r_bits": 0.25, "r_oracle": 1.25, "reached": 2})
        return {
            "scenario": scen.name,
            "sims": 2,
            "methods": {"paper": pts},
            "points": pts,
            "FI": {"r_oracle": 1.125, "reached": 2},
            "U": {"r_oracle": 0.875, "reached": 1},
        }

    monkeypatch.setattr(sweep, "run_sweep", fake)
    assert main(["sweep", "--scenario", "maze", "--lambdas", "0,0.01", "--sims", "2", "-q"]) == 0
    out = capsys.readouterr().out
    rows = {tuple(line.split()[:2]): line.split() for line in out.splitlines() if line.strip()}
    assert rows[("paper", "0")][2:] == ["-", "-", "1/2"]  # AS did not finish one run
    assert rows[("paper", "0.01")][2:] == ["0.250", "1.250", "2/2"]
    assert "0.904" not in out and "0.875" not in out and "1.125" in out
    assert "did not reach the goal" in out


def test_run_prints_no_cost_ratio_when_it_stops_short(tmp_path, capsys) -> None:
    from .procs import SMALL_SCENARIO

    scen = tmp_path / "short.toml"
    scen.write_text(SMALL_SCENARIO.replace("max_steps = 300", "max_steps = 5"))
    assert main(["run", "--scenario", str(scen), "--mode", "u"]) == 3  # the step cap
    out = capsys.readouterr().out
    assert "ratio -" in out and "stopped short of the goal" in out
    full = tmp_path / "full.toml"
    full.write_text(SMALL_SCENARIO)
    assert main(["run", "--scenario", str(full), "--mode", "fi"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if "accumulated cost" in x)
    cost, oracle, ratio = (float(line.split()[i]) for i in (2, 4, 6))
    assert ratio == pytest.approx(cost / oracle, abs=1e-3) and ratio >= 1


def test_tables_count_the_unfinished_runs_and_the_table_blanks_them() -> None:
    from tools.commands.episodes import format_table
    from tools.experiments.experiment import SimResult, tables

    def run(cost: float, reached: bool) -> dict:
        return {"cost": cost, "steps": 9, "reached": reached, "paper_bits": 8, "payload_bytes": 1}

    results = [
        SimResult(0, {}, 2.0, {"FI": run(2.0, True), "AS": run(2.5, True), "U": run(3.0, True)}),
        SimResult(1, {}, 2.0, {"FI": run(2.0, True), "AS": run(2.2, True), "U": run(0.5, False)}),
    ]
    tb = tables(results)
    assert [tb["frameworks"][f]["unfinished"] for f in ("FI", "AS", "U")] == [0, 0, 1]
    assert tb["frameworks"]["U"]["r_oracle"] < 1  # the partial cost: below the optimum
    row = next(x for x in format_table(tb).splitlines() if x.strip().startswith("r_oracle"))
    assert row.split()[1:] == ["1.000", "1.175", "-"]


def test_a_copy_without_hellos_is_named_as_such(recorded, tmp_path, capsys) -> None:
    """A copy an older `commap filter --topics` made (no Hellos) is not 'a run that never
    started': the line says what the file is and how to read it."""
    from mcap.records import Message

    from tools.recording.mcapio import RecordWriter

    rec = open_recording(recorded[0])
    hellos = {c.id for c in rec.channels.values() if "/hello/" in c.topic}
    old = tmp_path / "old.mcap"
    w = RecordWriter(old, rec.scan.header)
    for loc in rec.scan.records[1:]:
        if not (isinstance(loc.record, Message) and loc.record.channel_id in hellos):
            w.copy(loc.record)
    w.finish()
    code, _, err = run(capsys, "info", old)
    assert code == 1 and "never started" not in err and "a copy that dropped them" in err
    assert f"commap cat {old} --raw" in err and err.count("\n") == 1
    assert run(capsys, "cat", old, "--raw", "--limit", "1")[0] == 0
