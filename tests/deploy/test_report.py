"""`pursuit report` and `pursuit compare`: the tracks a run keeps, the figures drawn from
them, footstep detection, and the errors for inputs that cannot be drawn."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

PIL_Image = pytest.importorskip("PIL.Image")
pytest.importorskip("matplotlib")

from deploy.cli import main  # noqa: E402
from deploy.metrics import TRACK_STATUS_ARRAYS, RunMetrics  # noqa: E402
from deploy.report.footsteps import detect_footsteps  # noqa: E402
from robot_agent.process import STATUS_EVERY  # noqa: E402
from deploy.report.plotting import EVADER_COLOURS, PURSUER_COLOURS, robot_colours  # noqa: E402
from messages.telemetry import Status  # noqa: E402
from messages.world import RobotState, WorldState  # noqa: E402
from system.test_run import pursuit_run  # noqa: E402  (tests/ is on sys.path: see conftest.py)
from world_sim.scenario import load_scenario  # noqa: E402
from world_sim.track_log import TrackLog  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
OPEN_SCENARIO = REPO / "deploy" / "scenarios" / "open.toml"
MIN_FIGURE_PIXELS = (600, 500)
OBSTACLE_ON_WHITE = "#aeaeae"  # plotting.OBSTACLE_FACE at alpha 0.8 over the white background


@pytest.fixture(scope="module")
def lip_run(tmp_path_factory) -> Path:
    """A real 5 s `pursuit run` of the cylinder scenario on the LIP template."""
    out = tmp_path_factory.mktemp("lip-run")
    pursuit_run(out, "--scenario", "cylinder", "--fidelity", "lip", "--duration", "5")
    return out


def with_obstacles(out: Path) -> Path:
    """The open scenario with a turned box and a cylinder added (a scenario file of the test's own)."""
    path = out / "obstacles.toml"
    path.write_text(OPEN_SCENARIO.read_text() + """
[[obstacles]]
kind = "box"
x = 0.0
y = 1.0
yaw = 0.5
half_x = 0.6
half_y = 0.1

[[obstacles]]
kind = "cylinder"
x = -0.5
y = -0.8
radius = 0.3
""")
    return path


def synthetic_run(out: Path, captured_at: float | None = 7.0, duration: float = 12.0,
                  scenario: Path = OPEN_SCENARIO) -> Path:
    """A run directory as the launcher writes it, from made-up states fed through RunMetrics:
    the pursuer walks along +x at 0.1 m/s, the evader backs away at 0.05 m/s."""
    out.mkdir(parents=True, exist_ok=True)
    metrics = RunMetrics({"red": "pursuer", "blue": "evader"})
    track = TrackLog()
    for tick, time in enumerate(np.arange(0.0, duration, 0.05)):
        robots = []
        for name, x0, speed in (("red", -1.2, 0.1), ("blue", 0.0, 0.05)):
            x = x0 + speed * time
            robots.append(RobotState(name=name, base_pose=np.array([x, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0]),
                                     com=np.array([x, 0.0, 0.26]), left_sole=np.array([x, 0.05, 0.0]),
                                     right_sole=np.array([x, -0.05, 0.0])))
            metrics.on_status(Status(robot=name, tick=tick, time=float(time), role=metrics.roles[name],
                                     evading=name == "blue" and time > 2.0, commanded_speed=speed,
                                     commanded_turn_rate=0.0, heading_error=0.0, tick_ms=1.0, mpc_solve_ms=0.0,
                                     qp_fallbacks=0, late_ticks=0, missed_ticks=0, fell=False, state="walking"))
        track.add(WorldState(tick=tick, time=float(time), robots=tuple(robots)))
    metrics.use_world_tracks(track.arrays())  # as the launcher takes the world's track
    metrics.save_tracks(out / "tracks.npz")
    shutil.copyfile(scenario, out / "scenario.toml")
    # The made-up motion's own figures: the last state is at duration − 0.05 s, where the
    # gap 1.2 − 0.05·t is smallest.
    last = duration - 0.05
    speeds = {"red": 0.1, "blue": 0.05}
    summary = {"scenario": "open", "fidelity": "unicycle", "sim_time_s": duration,
               "captured": captured_at is not None, "capture_time_s": captured_at,
               "min_distance_m": 1.2 - 0.05 * last,
               "robots": {name: {"role": role, "path_length_m": round(speeds[name] * last, 4)}
                          for name, role in metrics.roles.items()}}
    (out / "summary.json").write_text(json.dumps(summary))
    return out


def colour_pixels(image_path: Path, colour: str, tolerance: int = 12) -> int:
    """How many pixels of the image are within ``tolerance`` (per channel) of ``colour``."""
    pixels = np.asarray(PIL_Image.open(image_path).convert("RGB")).astype(int)
    target = np.array([int(colour[i:i + 2], 16) for i in (1, 3, 5)])
    return int(np.sum(np.all(np.abs(pixels - target) <= tolerance, axis=2)))


def assert_figure(path: Path, *colours: str) -> None:
    """A valid PNG of a real figure's size in which each colour is drawn."""
    with PIL_Image.open(path) as image:
        assert image.format == "PNG"
        assert image.size[0] >= MIN_FIGURE_PIXELS[0] and image.size[1] >= MIN_FIGURE_PIXELS[1], image.size
    assert path.stat().st_size > 20_000
    for colour in colours:
        assert colour_pixels(path, colour) > 100, (path.name, colour)


def report(capsys, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


# --- what a run keeps ---------------------------------------------------------------------------


def test_a_run_keeps_tracks_that_match_its_summary(lip_run):
    summary = json.loads((lip_run / "summary.json").read_text())
    with np.load(lip_run / "tracks.npz", allow_pickle=False) as archive:
        tracks = {key: archive[key] for key in archive.files}
    for name, entry in summary["robots"].items():
        assert str(tracks[f"{name}/role"]) == entry["role"]
        time, torso = tracks[f"{name}/time"], tracks[f"{name}/torso_xy"]
        assert len(time) >= 400 and np.all(np.diff(time) > 0) and time[-1] == pytest.approx(5.0, abs=0.05)
        for key, shape in (("torso_xy", 2), ("com_xy", 2), ("left_sole", 3), ("right_sole", 3)):
            assert tracks[f"{name}/{key}"].shape == (len(time), shape)
        assert tracks[f"{name}/yaw"].shape == time.shape
        path_length = float(np.sum(np.linalg.norm(np.diff(torso, axis=0), axis=1)))
        assert path_length == pytest.approx(entry["path_length_m"], abs=1e-4)
        # The whole-body CoM sways about the torso on the LIP template but stays near it.
        assert np.max(np.linalg.norm(tracks[f"{name}/com_xy"] - torso, axis=1)) < 0.1
        status_time = tracks[f"{name}/status_time"]
        # A status every STATUS_EVERY ticks over the 5 s (and one more per start or stop of evading).
        assert len(status_time) >= 5.0 / (STATUS_EVERY * 0.01) and np.all(np.diff(status_time) >= 0)
        assert tracks[f"{name}/speed"].shape == tracks[f"{name}/turn_rate"].shape == status_time.shape
        assert tracks[f"{name}/evading"].dtype == bool
    # The pursuer commands v̄ all along (law (1)), as the scenario's controller table sets it.
    v_bar = load_scenario(lip_run / "scenario.toml").controller.get("velocity", {}).get("v_bar", 0.1)
    assert np.median(tracks["red/speed"]) == pytest.approx(v_bar, abs=1e-6)
    assert (lip_run / "scenario.toml").read_text() == (REPO / "deploy" / "scenarios" / "cylinder.toml").read_text()


def test_the_status_series_keep_the_memory_bound_of_the_metrics(tmp_path, monkeypatch):
    """The statuses' series stop at MAX_SAMPLES; the track is the world's, whole."""
    monkeypatch.setattr("deploy.metrics.MAX_SAMPLES", 5)
    run = synthetic_run(tmp_path / "bounded", duration=1.0)  # 20 states and 20 statuses per robot
    with np.load(run / "tracks.npz", allow_pickle=False) as archive:
        lengths = {key: len(archive[key]) for key in archive.files if not key.endswith("/role")}
    status = {key: n for key, n in lengths.items() if key.split("/")[1] in TRACK_STATUS_ARRAYS}
    assert len(status) == 2 * len(TRACK_STATUS_ARRAYS) and set(status.values()) == {5}, lengths
    assert {n for key, n in lengths.items() if key not in status} == {20}, lengths


# --- the figures --------------------------------------------------------------------------------


def test_report_draws_the_top_down_figure_and_the_time_plots(lip_run, capsys):
    code, out, err = report(capsys, "report", str(lip_run))
    assert code == 0, err
    topdown, timeplots = lip_run / "topdown.png", lip_run / "timeplots.png"
    assert out.split() == [str(topdown), str(timeplots)]
    assert_figure(topdown, PURSUER_COLOURS[0], EVADER_COLOURS[0])
    assert_figure(timeplots, PURSUER_COLOURS[0], EVADER_COLOURS[0])


def test_report_of_a_capture_among_a_box_and_a_cylinder(tmp_path, capsys):
    run = synthetic_run(tmp_path / "caught", scenario=with_obstacles(tmp_path))
    code, _, err = report(capsys, "report", str(run))
    assert code == 0, err
    assert_figure(run / "topdown.png", PURSUER_COLOURS[0], EVADER_COLOURS[0], OBSTACLE_ON_WHITE)


def test_compare_overlays_two_runs(lip_run, tmp_path, capsys):
    other = synthetic_run(tmp_path / "open", captured_at=None)
    out = tmp_path / "both.png"
    code, printed, err = report(capsys, "compare", str(lip_run), str(other), "--out", str(out), "--labels",
                                "cylinder,open")
    assert code == 0, err
    assert printed.strip() == str(out)
    assert_figure(out, PURSUER_COLOURS[0], EVADER_COLOURS[0])
    code, printed, err = report(capsys, "compare", str(other), str(other))  # the default place
    assert code == 0 and Path(printed.strip()) == other / "compare-open.png" and (other / "compare-open.png").is_file()


# --- footsteps ----------------------------------------------------------------------------------


def stepping_sole(steps: int, stance_s: float = 0.2, swing_s: float = 0.3, length: float = 0.06,
                  dt: float = 0.01) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """A sole that stands `stance_s`, then swings `length` forward in `swing_s`, `steps` times;
    (time, poses, the x of each stance)."""
    xs, stances, x = [], [], 0.0
    for step in range(steps):
        stances.append(x)
        xs += [x] * round(stance_s / dt)
        if step < steps - 1:
            n = round(swing_s / dt)
            xs += list(x + length * (1 - np.cos(np.pi * np.arange(1, n + 1) / n)) / 2)
            x += length
    xs = np.array(xs)
    poses = np.column_stack([xs, np.full_like(xs, 0.05), np.full_like(xs, 0.3)])
    return np.arange(len(xs)) * dt, poses, stances


def test_footsteps_are_where_a_sole_stood_still():
    time, poses, stances = stepping_sole(7)
    steps = detect_footsteps(time, poses)
    assert len(steps) == 7
    assert steps[:, 0] == pytest.approx(stances, abs=1e-3)
    assert steps[:, 1] == pytest.approx(0.05) and steps[:, 2] == pytest.approx(0.3)


def test_a_standing_sole_is_one_footstep_and_a_gliding_one_none():
    time = np.arange(0.0, 3.0, 0.01)
    rng = np.random.default_rng(0)
    standing = np.column_stack([1e-4 * rng.standard_normal(len(time)), np.zeros_like(time), np.zeros_like(time)])
    assert len(detect_footsteps(time, standing)) == 1
    gliding = np.column_stack([0.1 * time, np.zeros_like(time), np.zeros_like(time)])  # the unicycle template
    assert len(detect_footsteps(time, gliding)) == 0
    turning_in_place = np.column_stack([np.zeros_like(time), np.zeros_like(time), 0.5 * time])
    assert len(detect_footsteps(time, turning_in_place)) == 0
    assert len(detect_footsteps(time[:1], standing[:1])) == 0


# --- inputs that cannot be drawn ----------------------------------------------------------------


def test_a_directory_without_the_run_files_names_the_missing_one(tmp_path, capsys):
    code, _, err = report(capsys, "report", str(tmp_path / "absent"))
    assert code == 2 and "not a directory" in err
    code, _, err = report(capsys, "report", str(tmp_path))
    assert code == 2 and "summary.json: missing" in err and "Traceback" not in err
    run = synthetic_run(tmp_path / "old")
    (run / "tracks.npz").unlink()  # a run from before the tracks existed
    code, _, err = report(capsys, "report", str(run))
    assert code == 2 and "tracks.npz: missing" in err
    code, _, err = report(capsys, "compare", str(tmp_path / "old"), str(tmp_path / "old"))
    assert code == 2 and "tracks.npz: missing" in err
    run = synthetic_run(tmp_path / "no-scenario")
    (run / "scenario.toml").unlink()
    code, _, err = report(capsys, "report", str(run))
    assert code == 2 and "scenario.toml: missing" in err


def test_a_corrupt_or_incomplete_tracks_file_is_named(tmp_path, capsys):
    run = synthetic_run(tmp_path / "run")
    tracks = run / "tracks.npz"
    good = tracks.read_bytes()
    tracks.write_bytes(b"not a zip archive at all")
    code, _, err = report(capsys, "report", str(run))
    assert code == 2 and "tracks.npz: not a readable tracks file" in err
    tracks.write_bytes(good[: len(good) // 2])  # cut short
    code, _, err = report(capsys, "report", str(run))
    assert code == 2 and "tracks.npz" in err and "Traceback" not in err
    tracks.write_bytes(good)
    with np.load(tracks, allow_pickle=False) as archive:
        arrays = {key: archive[key] for key in archive.files if key != "blue/com_xy"}
    arrays["red/time"] = arrays["red/time"][::-1].copy()
    np.savez(tracks, **arrays)
    code, _, err = report(capsys, "report", str(run))
    assert code == 2 and "'blue/com_xy'" in err
    arrays["blue/com_xy"] = np.zeros((len(arrays["blue/time"]), 2))
    np.savez(tracks, **arrays)
    code, _, err = report(capsys, "report", str(run))
    assert code == 2 and "'red/time' is not increasing" in err
    (run / "summary.json").write_text("{ not json")
    code, _, err = report(capsys, "report", str(run))
    assert code == 2 and "summary.json: not readable JSON" in err


def test_without_matplotlib_the_commands_say_how_to_install_it(tmp_path, capsys, monkeypatch):
    run = synthetic_run(tmp_path / "run")
    for name in [name for name in sys.modules if name == "matplotlib" or name.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # `import matplotlib` now raises ImportError
    for args in (["report", str(run)], ["compare", str(run), str(run)]):
        code, _, err = report(capsys, *args)
        assert code == 2 and "pip install '.[report]'" in err and "Traceback" not in err
    assert not (run / "topdown.png").exists()


def test_more_robots_get_shades_of_red_and_blue():
    colours = robot_colours({"p1": "pursuer", "e1": "evader", "p2": "pursuer", "e2": "evader"})
    assert colours["p1"] == PURSUER_COLOURS[0] and colours["p2"] == PURSUER_COLOURS[1]
    assert colours["e1"] == EVADER_COLOURS[0] and colours["e2"] == EVADER_COLOURS[1]
    assert not set(PURSUER_COLOURS) & set(EVADER_COLOURS)
