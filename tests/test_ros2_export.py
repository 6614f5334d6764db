"""``commap export RUN.mcap OUT --ros2``: a rosbag2 bag read back with rosbags' own reader."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from tools.recording.model import open_recording
from tools.recording.replay import replay_steps
from tools.recording.ros2 import occupancy
from tools.recording.views import Placement, placement_of
from world.episode import Episode

from .recording_helpers import make_recording, small_scenario
from .test_foxglove_live import recorded_estimates
from .test_recording_tools import commap

REPO = Path(__file__).resolve().parents[1]
TURTLEBOT_YAML = REPO / "benchmarks" / "suite" / "maps" / "turtlebot3_world.yaml"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Episode]:
    tmp = tmp_path_factory.mktemp("ros2")
    ep, _ = make_recording(tmp / "run.mcap", small_scenario(tmp))
    return tmp / "run.mcap", ep


def read_bag(bag: Path) -> tuple[dict[str, str], dict[str, list[tuple[int, object]]]]:
    ts = get_typestore(Stores.ROS2_JAZZY)
    types, msgs = {}, {}
    with Reader(bag) as r:
        for c in r.connections:
            types[c.topic] = c.msgtype
        for c, t, raw in r.messages():
            msgs.setdefault(c.topic, []).append((t, ts.deserialize_cdr(raw, c.msgtype)))
    return types, msgs


def test_every_message_reads_back_and_equals_the_recording(
    recorded: tuple[Path, Episode], tmp_path: Path
) -> None:
    path, ep = recorded
    bag = tmp_path / "bag"
    r = commap("export", str(path), str(bag), "--ros2")
    assert r.returncode == 0, r.stderr
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap" and meta["version"] == 9
    assert (bag / meta["relative_file_paths"][0]).is_file()
    types, msgs = read_bag(bag)
    assert meta["message_count"] == sum(len(v) for v in msgs.values())
    assert types == {
        "/map": "nav_msgs/msg/OccupancyGrid",
        "/supporter/route": "nav_msgs/msg/Path",
        "/seeker/estimate": "nav_msgs/msg/OccupancyGrid",
        "/seeker/trail": "nav_msgs/msg/Path",
        "/seeker/plan": "nav_msgs/msg/Path",
        "/seeker/pose": "geometry_msgs/msg/PoseStamped",
        "/supporter/pose": "geometry_msgs/msg/PoseStamped",
        "/abstraction": "std_msgs/msg/String",
    }
    per_topic = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert per_topic["/map"]["topic_metadata"]["offered_qos_profiles"][0]["durability"] == (
        "transient_local"
    )
    rec = open_recording(path)
    rows, cols = rec.config.shape
    ((_, grid),) = msgs["/map"]
    assert (grid.info.width, grid.info.height, grid.info.resolution) == (cols, rows, 1.0)
    truth = np.asarray(grid.data).reshape(rows, cols)[::-1]  # ROS: row 0 at the origin, below
    assert np.array_equal(truth, np.rint(100 * rec.truth))

    steps = [s for _, s in replay_steps(rec)]
    estimates = recorded_estimates(rec)
    assert len(msgs["/seeker/estimate"]) == len(steps) == len(estimates) == ep.steps
    for (_, g), s, x in zip(msgs["/seeker/estimate"], steps, estimates, strict=True):
        data = np.asarray(g.data).reshape(rows, cols)[::-1]
        known = s.known.reshape(rows, cols)
        assert np.array_equal(data[~known], np.full((~known).sum(), -1))  # unknown: -1
        assert np.array_equal(data[known], np.rint(100 * x.reshape(rows, cols)[known]))
        assert np.all(x.reshape(rows, cols)[~known] == 0.5)  # what it knows nothing of: the prior
    assert 0 < s.known.sum() < s.known.size  # both kinds of cell were checked

    trail = [(round(rows - p.pose.position.y - 0.5), round(p.pose.position.x - 0.5))
             for p in msgs["/seeker/trail"][-1][1].poses]  # fmt: skip
    assert trail == ep.trail
    assert (
        len(msgs["/supporter/pose"])
        == ep.messages
        == len(rec.config.supporter_route[: ep.messages])
    )
    docs = [json.loads(m.data) for _, m in msgs["/abstraction"]]
    assert [d["theta"] for d in docs if d["theta"] is not None] == ep.thetas
    assert [bytes.fromhex(d["payload"]) for d in docs if d["payload"]] == ep.payloads
    assert docs[-1]["bits"] == ep.paper_bits
    stamps = [t for _, t in [(0, m.header.stamp) for _, m in msgs["/seeker/pose"]]]
    assert [s.sec * 10**9 + s.nanosec for s in stamps] == [t for t, _ in msgs["/seeker/pose"]]


def test_an_existing_output_is_refused_then_replaced_with_force(
    recorded: tuple[Path, Episode], tmp_path: Path
) -> None:
    path, _ = recorded
    bag = tmp_path / "bag"
    bag.mkdir()
    r = commap("export", str(path), str(bag), "--ros2")
    assert r.returncode == 64 and "exists" in r.stderr and "--force" in r.stderr
    r = commap("export", str(path), str(bag), "--ros2", "--force")
    assert r.returncode == 0, r.stderr
    assert (bag / "metadata.yaml").is_file() and not (tmp_path / ".bag.partial").exists()


def test_occupancy_convention() -> None:
    x = np.array([[0.0, 0.004, 0.006], [0.5, 1.0, np.nan]])
    known = np.array([[True, True, True], [True, False, True]])
    assert occupancy(x).tolist() == [50, 100, -1, 0, 0, 1]  # bottom row first
    assert occupancy(x, known).tolist() == [50, -1, -1, 0, 0, 1]


def test_a_map_server_map_is_placed_where_its_yaml_says() -> None:
    """Uncropped at full resolution, each cell is its pixel: map_server puts pixel (i, j) of an
    H-row image at origin + ((j + ½) r, (H − i − ½) r). Cropped and resampled, the grid covers
    exactly the crop box, with cells as large as the pixels they were made of."""
    doc = yaml.safe_load(TURTLEBOT_YAML.read_text())
    res, (ox, oy, _) = doc["resolution"], doc["origin"]
    spec = {"file": str(TURTLEBOT_YAML), "size": None, "crop": None, "unknown": "occupied"}
    from world.mapsource import load

    full = load(SimpleNamespace(**spec, resample="mean", crop_margin=0, options={}))
    h = full.truth.shape[0]
    rec = SimpleNamespace(scenario={"map": spec}, truth=full.truth)
    place, note = placement_of(rec)  # type: ignore[arg-type]
    assert note == "" and place.resolution == pytest.approx(res)
    for i, j in [(0, 0), (h - 1, 0), (17, 250)]:
        assert place.centre((i, j), h) == pytest.approx(
            (ox + (j + 0.5) * res, oy + (h - i - 0.5) * res)
        )

    spec = {**spec, "size": 64, "crop": "known", "resample": "max"}
    small = load(SimpleNamespace(**spec, crop_margin=0, options={}))
    r0, c0, r1, c1 = small.box
    rows, cols = small.truth.shape
    place, _ = placement_of(SimpleNamespace(scenario={"map": spec}, truth=small.truth))  # type: ignore[arg-type]
    assert place.resolution == pytest.approx(res * (c1 - c0) / cols)
    assert place.point(0, 0) == pytest.approx((ox + c0 * res, oy + (h - r1) * res))
    assert place.point(cols, rows) == pytest.approx(
        (ox + c1 * res, oy + (h - r1) * res + rows * place.resolution)
    )
    assert placement_of(
        SimpleNamespace(scenario={"map": {"generator": "maze"}}, truth=small.truth)
    ) == (  # type: ignore[arg-type]
        Placement(),
        "",
    )


def test_a_map_server_run_exports_where_its_yaml_places_it(tmp_path: Path) -> None:
    """A run on a map_server map (made by `commap scenario new`): the bag's grids carry the
    YAML's resolution, scaled by the resampling, and its origin moved to the crop's corner; the
    Foxglove views the same placement."""
    scen = tmp_path / "tb.toml"
    r = commap(
        "scenario", "new", str(TURTLEBOT_YAML), "--size", "24", "--crop", "known",
        "--unknown", "occupied", "--out", str(scen),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    from world.mapsource import load
    from world.scenario import load_scenario

    s = load_scenario(scen)
    make_recording(tmp_path / "run.mcap", s)
    loaded = load(s.map)
    r0, c0, r1, c1 = loaded.box
    rows, cols = loaded.truth.shape
    doc = yaml.safe_load(TURTLEBOT_YAML.read_text())
    res, (ox, oy, _) = doc["resolution"], doc["origin"]
    h = loaded.file_shape[0]
    r = commap("export", str(tmp_path / "run.mcap"), str(tmp_path / "bag"), "--ros2")
    assert r.returncode == 0, r.stderr
    sx, sy = res * (c1 - c0) / cols, res * (r1 - r0) / rows
    if abs(sx - sy) > 1e-9 * sx:  # a crop resampled to whole cells: say the cells are not square
        assert r.stderr == (
            f"commap export: the map's cells are {sx:g} x {sy:g} m (resampled unevenly); "
            f"placed as {sx:g} m squares\n"
        )
    _, msgs = read_bag(tmp_path / "bag")
    for topic in ("/map", "/seeker/estimate"):
        info = msgs[topic][0][1].info
        assert (info.width, info.height) == (cols, rows)
        assert info.resolution == pytest.approx(res * (c1 - c0) / cols)
        assert (info.origin.position.x, info.origin.position.y) == pytest.approx(
            (ox + c0 * res, oy + (h - r1) * res)
        )
    r = commap("export", str(tmp_path / "run.mcap"), str(tmp_path / "viz.mcap"))
    assert r.returncode == 0, r.stderr
    with open(tmp_path / "viz.mcap", "rb") as fh:
        grid = next(
            json.loads(m.data)
            for _, _, m in make_reader(fh).iter_messages(topics=["/viz/true_map"])
        )
    assert grid["cell_size"]["x"] == pytest.approx(res * (c1 - c0) / cols)
    assert grid["pose"]["position"]["x"] == pytest.approx(ox + c0 * res)
