"""What the viewer opens on, read back from real recordings: the layout (the blueprint the
file carries), the robots' colours in the plots, the episode's description; and live
viewing into a real Rerun gRPC server, the `rerun` CLI's `--save` mode (a headless
server that writes what it is sent to a file: what a viewer would have been shown)."""

from __future__ import annotations

import collections
import json
import math
import signal
import subprocess
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from deploy.errors import UsageError
from deploy.recording import live, synthetic
from deploy.recording.recorder import SessionLog, counts_path
from deploy.recording.scene import CAMERA_DISTANCE_M, blueprint, camera_on
from loopback import client, free_port
from messages.keys import Keys
from test_recorder import REPO, Publisher, router, start, stop, temporal_rows, verify, wait_for_recorder  # noqa: F401

PANEL = {1: "hidden", 2: "collapsed", 3: "expanded"}  # rerun.blueprint.components.PanelState
CONTAINER = {1: "tabs", 2: "horizontal", 3: "vertical", 4: "grid"}  # ...ContainerKind


# --- reading a recording back --------------------------------------------------------------


def _reader(path: Path) -> RrdReader:
    with warnings.catch_warnings():  # a live viewer's file has no footer: read by a whole-file scan
        warnings.simplefilter("ignore")
        return RrdReader(str(path))


def _components(chunks) -> dict[str, dict[str, list]]:
    """Entity path (without the leading /) → component → its last row's batch."""
    parts: dict[str, dict[str, list]] = collections.defaultdict(dict)
    for chunk in chunks:
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" in name:
                values = [v for v in batch.column(name).to_pylist() if v is not None]
                if values:
                    parts[chunk.entity_path.lstrip("/")][name] = values[-1]
    return parts


@dataclass
class Layout:
    """A blueprint as the file carries it."""

    parts: dict[str, dict[str, list]]

    def of(self, path: str, component: str):
        batch = self.parts.get(path, {}).get(component)
        return None if batch is None else batch[0] if len(batch) == 1 else batch

    def views(self, kind: str) -> dict[str, str]:
        """origin → view path, of the views of one class."""
        return {self.of(p, "ViewBlueprint:space_origin"): p for p in self.parts
                if self.of(p, "ViewBlueprint:class_identifier") == kind}

    def container(self, path: str) -> tuple[str, list[str]]:
        return CONTAINER[self.of(path, "ContainerBlueprint:container_kind")], \
            list(self.parts[path]["ContainerBlueprint:contents"])

    def parent(self, child: str) -> str:
        return next(p for p, c in self.parts.items() if child in c.get("ContainerBlueprint:contents", []))


def layouts(path: Path) -> list[Layout]:
    reader = _reader(path)
    return [Layout(_components(reader.stream(store=store).to_chunks())) for store in reader.blueprints()]


def statics(path: Path) -> dict[str, dict[str, list]]:
    return _components(c for c in _reader(path).stream().to_chunks() if c.is_static)


def rgb(packed: int) -> tuple[int, int, int]:
    return (packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255


# --- the layout ------------------------------------------------------------------------------


DESCRIPTION = "two NAOs walking past a cylinder and a wall"


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A real recording of the synthetic session, made as the recorder makes it."""
    out = tmp_path_factory.mktemp("view") / "view.rrd"
    rec = rr.RecordingStream("humanoid-pursuit", recording_id="view-test")
    live.open_sinks(rec, out, None, blueprint())
    book = SessionLog(rec, Keys("unit"), descriptions={"synthetic": DESCRIPTION, "another": "not this one"})
    for key, payload in synthetic.messages("unit", 30):
        book.sample(key, payload)
    book.flush()
    live.close(rec, None)
    return out


def test_the_recording_opens_with_the_camera_a_few_metres_from_the_robots(recording):
    verify(recording)
    # The default at the start, without a camera of its own; once the robots were seen, sent
    # again with the camera on them (the viewer's screenshot shows it is the one in use).
    unframed, framed = sorted(layouts(recording), key=lambda lay: _eye(lay) is not None)
    assert unframed.views("3D") and _eye(unframed) is None
    eye = framed.views("3D")["world"] + "/EyeControls3D"
    position = np.array(framed.of(eye, "EyeControls3D:position"))
    target = np.array(framed.of(eye, "EyeControls3D:look_target"))
    starts = np.array([xy for _, _, (*xy, _) in synthetic.ROBOTS])  # where the robots stand at tick 0
    middle = starts.mean(axis=0)
    assert np.linalg.norm(target[:2] - middle) < 0.05 and 0.0 < target[2] < 0.57  # at the pair, below a NAO's head
    offset = position - target
    assert 2.0 <= np.linalg.norm(offset) <= 5.0  # a few metres away
    elevation = math.degrees(math.atan2(offset[2], np.linalg.norm(offset[:2])))
    assert 20.0 <= elevation <= 60.0  # from above, at an angle
    pair = (starts[1] - starts[0]) / np.linalg.norm(starts[1] - starts[0])
    assert abs(offset[:2] @ pair) / np.linalg.norm(offset[:2]) < 0.05  # across their line: side by side
    assert all(np.linalg.norm(position - [*xy, 0.3]) < 5.0 for xy in starts)


def _eye(layout: Layout) -> list | None:
    return layout.of(layout.views("3D")["world"] + "/EyeControls3D", "EyeControls3D:position")


def test_the_plots_are_few_and_tall_the_panels_collapsed_the_events_and_the_episode_in_view(recording):
    layout = next(lay for lay in layouts(recording) if _eye(lay) is not None)
    plots = layout.views("TimeSeries")
    assert set(plots) == {f"plots/{p}" for p in ("distance", "speed", "turn_rate", "heading", "timing", "late", "feet")}
    # At most four plots one above the other: the controller's diagnostics share one place as tabs.
    kind, column = layout.container(layout.parent(plots["plots/distance"]))
    assert kind == "vertical" and len(column) <= 4
    tabs = layout.parent(plots["plots/timing"])
    assert layout.container(tabs) == ("tabs", [plots[f"plots/{p}"] for p in ("heading", "timing", "late", "feet")])
    assert f"container/{tabs.split('/')[1]}" in column
    # No legend over the data of the plots that have one series per robot (in its colour).
    for p in ("distance", "speed", "turn_rate"):
        assert layout.of(plots[f"plots/{p}"] + "/PlotLegend", "PlotLegend:visible") is False
    # The scene takes most of the window; the events log and the episode share the rest of its column.
    scene = layout.views("3D")["world"]
    kind, left = layout.container(layout.parent(scene))
    shares = layout.of(layout.parent(scene), "ContainerBlueprint:row_shares")
    assert kind == "vertical" and left[0] == scene and shares[0] / sum(shares) >= 0.6
    bottom = layout.parent(layout.views("TextLog")["log"])
    assert bottom == layout.parent(layout.views("TextDocument")["episode"]) and bottom == left[1]
    assert shares[1] / sum(shares) >= 0.2  # ~8 lines of the log on a 1000-pixel screen
    assert PANEL[layout.of("blueprint_panel", "PanelBlueprint:state")] == "collapsed"
    assert PANEL[layout.of("selection_panel", "PanelBlueprint:state")] == "collapsed"
    assert PANEL[layout.of("time_panel", "TimePanelBlueprint:state")] == "collapsed"  # its bar, not its tree
    assert layout.of("time_panel", "TimePanelBlueprint:timeline") == "sim_time"


def test_every_series_of_a_robot_is_drawn_in_the_robots_colour(recording):
    static = statics(recording)
    body = {robot: rgb(static[f"world/robots/{robot}/links/boxes"]["Boxes3D:colors"][0]) for robot in ("red", "blue")}
    assert body["red"][0] > 2 * body["red"][2] and body["blue"][2] > 2 * body["blue"][0]  # red is red, blue blue
    for robot, color in body.items():
        for series in ("speed", "turn_rate", "heading/{}/error", "timing", "late", "feet"):
            path = f"plots/{series.format(robot)}" if "{}" in series else f"plots/{series}/{robot}"
            colors = [rgb(c) for c in static[path]["SeriesLines:colors"]]
            assert colors[0] == color, path
            # A robot's further series in one plot: its colour, lighter (never another robot's).
            for lighter in colors[1:]:
                assert all(a >= b for a, b in zip(lighter, color)) and lighter != color, path
    assert rgb(static["plots/distance/red-blue"]["SeriesLines:colors"][0]) == body["red"]  # the pursuer's


def test_the_episode_is_described_beside_the_scene(recording):
    text = statics(recording)["episode"]["TextDocument:text"][0]
    for part in ("synthetic", DESCRIPTION, "red", "pursuer", "blue", "evader", "mujoco", "lockstep", "10 ms"):
        assert part in text, part
    assert "not this one" not in text


@pytest.mark.parametrize("obstacle_y", [0.8, -0.8])
def test_the_camera_looks_across_the_pair_from_the_side_away_from_the_obstacles(obstacle_y):
    robots = [(-1.0, 0.3), (0.6, 0.3)]
    camera = camera_on(robots, [(0.0, 0.3 + obstacle_y)])
    offset = np.array(camera.position) - camera.target
    assert offset[0] == pytest.approx(0.0, abs=1e-9) and np.sign(offset[1]) == -np.sign(obstacle_y)
    assert camera.target[:2] == pytest.approx((-0.2, 0.3))
    # A diagonal pair, no obstacle: across the diagonal; one robot: at the nearest distance.
    diagonal = camera_on([(0.0, 0.0), (1.0, 1.0)])
    offset = np.array(diagonal.position) - diagonal.target
    assert offset[:2] @ [1.0, 1.0] == pytest.approx(0.0, abs=1e-9)
    alone = camera_on([(2.0, -1.0)])
    assert np.linalg.norm(np.array(alone.position) - alone.target) == pytest.approx(CAMERA_DISTANCE_M[0])


# --- live viewing ---------------------------------------------------------------------------


@dataclass
class Viewer:
    url: str
    saved: Path
    process: subprocess.Popen


@pytest.fixture
def viewer(tmp_path):
    """A real Rerun gRPC server on a free loopback port (the CLI's binary itself: its pid is
    the server's), saving what it is sent."""
    port = free_port()
    saved = tmp_path / "viewer.rrd"
    process = subprocess.Popen([*live.rerun_command(), "--bind", "127.0.0.1", "--port", str(port), "--save",
                                str(saved)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    try:
        give_up = time.monotonic() + 20.0
        while not live.answers(url, timeout=0.2):
            assert process.poll() is None and time.monotonic() < give_up, "the Rerun server did not start"
            time.sleep(0.1)
        yield Viewer(url, saved, process)
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGCONT)
            process.terminate()
        process.wait(10)


def _publish_session(router: str, session_name: str, out: Path, view: str, ticks: int, midway=None):
    """A `pursuit record --view` subprocess recording the synthetic session; ``midway()``
    runs when half of it is published. Returns the recorder's exit code, stderr and the
    published counts."""
    keys = Keys(session_name)
    session = client(router)
    recorder = None
    try:
        recorder = start("record", "--out", str(out), "--session", session_name, "--connect", router, "--view", view)
        wait_for_recorder(session, keys)
        pub = Publisher(session)
        messages = list(synthetic.messages(session_name, ticks))
        for i, (key, payload) in enumerate(messages):
            pub.put(key, payload)
            if midway is not None and i == len(messages) // 2:
                midway()
        time.sleep(1.0)  # in flight → in the recorder's queue
        code, _, err = stop(recorder, timeout=20.0)
        recorder = None
    finally:
        session.close()
        if recorder is not None:
            stop(recorder)
    return code, err, pub.counts


def test_view_streams_the_whole_recording_into_a_running_viewer_and_the_file_still_verifies(tmp_path, router, viewer):
    out = tmp_path / "live.rrd"
    code, err, published = _publish_session(router, "livetest", out, viewer.url, 40)
    assert code == 0, err[-3000:]
    verify(out)
    counts = json.loads(counts_path(out).read_text())
    assert counts["received"] == dict(published) == counts["logged"]
    recorded = temporal_rows(out)
    give_up = time.monotonic() + 20.0  # the server writes what it got on its own time
    while (shown := _rows(viewer.saved)) != recorded and time.monotonic() < give_up:
        time.sleep(0.5)
    assert shown == recorded  # every row of every entity, live
    assert any(_eye(lay) is not None for lay in layouts(viewer.saved))  # and the layout, its camera on the robots


def _rows(path: Path) -> dict[str, int]:
    rows: collections.Counter = collections.Counter()
    if path.exists():
        for chunk in _reader(path).stream().to_chunks():
            if not chunk.is_static:
                rows[chunk.entity_path] += chunk.num_rows
    return rows


@pytest.mark.parametrize("how", ["closed", "frozen"])
def test_a_viewer_that_goes_away_or_freezes_costs_the_recording_nothing(tmp_path, router, viewer, how):
    out = tmp_path / "left.rrd"

    def leave() -> None:
        if how == "closed":
            viewer.process.kill()
            viewer.process.wait()
        else:  # stops reading: its socket fills, it never answers the end of the stream
            viewer.process.send_signal(signal.SIGSTOP)

    code, err, published = _publish_session(router, f"left{how}", out, viewer.url, 60, midway=leave)
    assert code == 0, err[-3000:]  # and within the stop's timeout: the recorder did not wait for the viewer
    verify(out)
    counts = json.loads(counts_path(out).read_text())
    assert counts["received"] == dict(published) == counts["logged"] and counts["unlogged"] == 0
    rows = temporal_rows(out)
    assert rows["/world/robots/red/links/boxes"] == published[Keys(f"left{how}").world_state()]
    assert "live viewer" in err  # said, not silent


def test_view_refuses_a_viewer_it_cannot_reach_before_recording_anything(tmp_path):
    out = tmp_path / "none.rrd"
    entry = "import sys; from deploy.cli import main; sys.exit(main())"
    result = subprocess.run([sys.executable, "-c", entry, "record", "--out", str(out), "--session", "x",
                             "--view", str(free_port())], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "no Rerun viewer answers there" in result.stderr
    assert not out.exists()
    assert live.viewer_url("9876") == "rerun+http://127.0.0.1:9876/proxy"
    for bad in ("http://127.0.0.1:9876/proxy", "rerun+http://127.0.0.1/proxy", "rerun+http://127.0.0.1:9876/",
                "rerun+http://127.0.0.1:port/proxy"):
        with pytest.raises(UsageError, match="not a Rerun viewer's URL"):
            live.viewer_url(bad)


def test_spawning_a_viewer_without_a_display_says_what_to_do(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(UsageError, match=r"no display here.*--view rerun\+http://THAT_HOST:9876/proxy"):
        live.spawn_viewer(free_port(), tmp_path / "viewer.log")
    assert not (tmp_path / "viewer.log").exists()


def test_run_with_view_streams_the_session_live(tmp_path, viewer):
    out = tmp_path / "run"
    result = subprocess.run([sys.executable, "-m", "deploy.cli", "run", "--out", str(out), "--quiet", "--scenario",
                             "open", "--fidelity", "unicycle", "--duration", "2", "--view", viewer.url],
                            cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["recording"]["lossless"]
    verify(out / "session.rrd")
    recorded = temporal_rows(out / "session.rrd")
    give_up = time.monotonic() + 20.0
    while (shown := _rows(viewer.saved)) != recorded and time.monotonic() < give_up:
        time.sleep(0.5)
    states = summary["recording"]["published"][Keys(summary["session"]).world_state()]
    assert shown == recorded and shown["/plots/distance/red-blue"] == states > 0
