"""The tools on recordings of the real three processes: `commap demo`, republish, a killed world."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import zenoh
from mcap.reader import make_reader
from PIL import Image

from tools.demo import run_demo
from tools.recording.info import info
from tools.recording.mcapio import scan
from tools.recording.model import open_recording
from tools.recording.show import summary_lines
from tools.runtime.net import free_port

from .procs import Procs
from .recording_helpers import SMALL
from .test_recording_files import stream_count
from .test_recording_tools import commap

pytestmark = pytest.mark.integration
DEMO_RUN = "rec-demo"


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str]]:
    """`commap demo --scenario maze` (its recording and the summary lines it printed)."""
    tmp = tmp_path_factory.mktemp("demo")
    old = Path.cwd()
    os.chdir(tmp)  # the demo writes runs/<run-id>.mcap under the working directory
    try:
        code, text, _ = run_demo("maze", "as", 240, run_id=DEMO_RUN)  # kills its processes
    finally:
        os.chdir(old)
    assert code == 0, text
    printed = [line.strip() for line in text.splitlines()]
    printed[0] = printed[0].removeprefix(f"run {DEMO_RUN}: ")
    return tmp / "runs" / f"{DEMO_RUN}.mcap", [p for p in printed if not p.startswith("recording:")]


def test_info_reproduces_the_demo_summary(demo: tuple[Path, list[str]]) -> None:
    path, printed = demo
    assert summary_lines(info(open_recording(path))) == printed
    r = commap("info", str(path))
    assert r.returncode == 0, r.stderr
    shown = [line.strip() for line in r.stdout.splitlines()]
    start = shown.index(printed[0])
    assert shown[start : start + len(printed)] == printed
    assert "the writer's summary metadata agrees" in r.stdout
    r = commap("info", str(path), "--json")
    assert r.returncode == 0 and '"paper_bits"' in r.stdout


def test_replay_verify_passes_on_the_demo(demo: tuple[Path, list[str]]) -> None:
    r = commap("replay", str(demo[0]), "--verify")
    assert r.returncode == 0, r.stderr
    assert "verified" in r.stdout and "estimates exactly" in r.stdout


def test_render_the_demo(demo: tuple[Path, list[str]], tmp_path: Path) -> None:
    r = commap("render", str(demo[0]), "--out", str(tmp_path), "--tick", "30")
    assert r.returncode == 0, r.stderr
    (png,) = tmp_path.glob("*.png")
    with Image.open(png) as im:
        px = np.asarray(im.convert("RGB")).astype(int)
    red = (px[..., 0] > 180) & (px[..., 1] < 80) & (px[..., 2] < 80)
    blue = (px[..., 2] > 180) & (px[..., 0] < 80)
    assert red.sum() > 100 and blue.sum() > 100  # the routes are drawn


@pytest.fixture
def router() -> Iterator[tuple[str, list[tuple[str, bytes]]]]:
    """A Zenoh router in this process that records every commap/** sample it gets."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", f'["{endpoint}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    got: list[tuple[str, bytes]] = []
    with zenoh.open(conf) as s:
        sub = s.declare_subscriber(
            "commap/**", lambda x: got.append((str(x.key_expr), x.payload.to_bytes()))
        )
        yield endpoint, got
        sub.undeclare()


def test_republish_is_received_message_for_message(
    demo: tuple[Path, list[str]], router: tuple[str, list[tuple[str, bytes]]]
) -> None:
    endpoint, got = router
    want = [(m.topic, m.data) for m in open_recording(demo[0]).messages if m.suffix]
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "tools.cli",
            "replay",
            str(demo[0]),
            "--republish",
            "--connect",
            endpoint,
            "--rate",
            "20",
            "--wait",
            "10",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        _, err = p.communicate(timeout=90)
        assert p.returncode == 0, err
        deadline = time.monotonic() + 5
        while len(got) < len(want) and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        if p.poll() is None:
            os.kill(p.pid, signal.SIGKILL)
            p.wait(timeout=10)
    assert f"republished {len(want)} messages" in err
    assert got == want


def test_a_world_killed_mid_run_is_recovered(tmp_path: Path) -> None:
    (tmp_path / "small.toml").write_text(SMALL)
    endpoint, rec = f"tcp/127.0.0.1:{free_port()}", tmp_path / "run.mcap"
    procs = Procs(tmp_path)
    try:
        procs.start(
            "world",
            "world",
            "--scenario",
            "small.toml",
            "--listen",
            endpoint,
            "--run-id",
            "k1",
            "--record",
            str(rec),
            "--pace",
            "0.05",
        )
        # a world gone is waited for up to --peer-timeout (it may come back): keep it short
        procs.start("seeker", "seeker", "--connect", endpoint, "--peer-timeout", "3")
        procs.start("supporter", "supporter", "--connect", endpoint, "--peer-timeout", "3")
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (not rec.exists() or stream_count(rec) < 60):
            time.sleep(0.2)
        assert procs.procs["world"].poll() is None, "the run ended before it could be killed"
        os.kill(procs.procs["world"].pid, signal.SIGKILL)
        procs.wait("world", 10)
        assert procs.wait("seeker", 30)[0] == 2  # the world's token gone for 3 s
        assert procs.wait("supporter", 30)[0] == 2
    finally:
        procs.kill_all()
    with open(rec, "rb") as fh, pytest.raises(Exception):  # noqa: B017 - a cut file: it refuses
        list(make_reader(fh).iter_messages())
    flushed = stream_count(rec)  # the messages up to the file's last complete record
    assert flushed >= 60 and not scan(rec).complete
    r = commap("recover", str(rec), str(tmp_path / "fixed.mcap"))
    # the recorder writes whole chunks: killed between two, the file lacks only its summary
    ended_cleanly = scan(rec).readable_bytes == rec.stat().st_size
    assert r.returncode == (0 if ended_cleanly else 3), r.stdout + r.stderr
    with open(tmp_path / "fixed.mcap", "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        n = sum(1 for _ in reader.iter_messages())
    assert summary is not None and summary.statistics.message_count == n >= flushed
    assert (
        f"copied {n} messages" in r.stdout
        if ended_cleanly
        else f"recovered {n} messages" in r.stdout
    )
    r = commap("replay", str(tmp_path / "fixed.mcap"), "--verify")
    assert r.returncode == 0 and "no End recorded" in r.stdout, r.stdout + r.stderr
    r = commap("info", str(tmp_path / "fixed.mcap"))
    assert r.returncode == 0 and "the writer did not finish" in r.stdout, r.stderr


def test_two_demos_started_at_once_make_two_whole_recordings(tmp_path: Path) -> None:
    from concurrent.futures import ThreadPoolExecutor

    from tools.recording.doctor import diagnose

    (tmp_path / "small.toml").write_text(SMALL)
    old = Path.cwd()
    os.chdir(tmp_path)  # both demos write runs/<run-id>.mcap here
    try:
        with ThreadPoolExecutor(2) as pool:
            runs = list(pool.map(lambda _: run_demo("small.toml", "as", 240), range(2)))
    finally:
        os.chdir(old)
    assert [code for code, _, _ in runs] == [0, 0], [text for _, text, _ in runs]
    records = {tmp_path / s["record"] for _, _, s in runs}
    assert len(records) == 2 and len(list((tmp_path / "runs").iterdir())) == 2
    for path in records:
        d = diagnose(path)
        assert d.ok, d.problems
