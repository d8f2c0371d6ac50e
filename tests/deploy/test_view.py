"""What the viewer opens on, read back from a real recording: the layout (the blueprint the
file carries), the robots' colours in the plots, the episode's description."""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from deploy.recording import synthetic
from deploy.recording.recorder import SessionLog
from deploy.recording.scene import CAMERA_DISTANCE_M, blueprint, camera_on
from messages.keys import Keys
from test_recorder import verify

PANEL = {1: "hidden", 2: "collapsed", 3: "expanded"}  # rerun.blueprint.components.PanelState
CONTAINER = {1: "tabs", 2: "horizontal", 3: "vertical", 4: "grid"}  # ...ContainerKind


# --- reading a recording back --------------------------------------------------------------


def _reader(path: Path) -> RrdReader:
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
    rec.save(out, default_blueprint=blueprint())
    book = SessionLog(rec, Keys("unit"), descriptions={"synthetic": DESCRIPTION, "another": "not this one"})
    for key, payload in synthetic.messages("unit", 30):
        book.sample(key, payload)
    book.flush()
    rec.flush()
    rec.disconnect()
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
