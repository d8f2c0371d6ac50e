"""The paper's Section V scenarios (deploy/scenarios/*.toml) as whole `pursuit run`
sessions, judged on what the paper shows, at the fast fidelities and lengths that fit CI:

- `open`, unicycle: one circular limit cycle, same speed, relative heading π/2;
- `cylinder`, lip: the robots settle on a cycle around the cylinder (Fig. 7);
- `wall`, lip: the cycle is pushed away from the wall and keeps moving away (Fig. 9);
- `clutter`, lip: the evader is never captured, no obstacle is touched (Fig. 10);
- `on-path`, lip: a cylinder on the open-field cycle, in the evader's way: it goes round
  and is not caught (the extended rules; the Section V files keep the paper's);
- `two-pursuers`: three agents, pairs named in the summary;
- frame invariance: a scenario moved rigidly gives the same motion, moved;
- the MuJoCo acceptance: each of the four paper scenarios for its full 120 s with two
  walking NAOs (`test_mujoco_scenario`, one run each; `-s` prints each run's figures and
  wall time). How fast MuJoCo runs against lip is a speed: `pursuit bench system`.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from test_run import EXACT_LOCKSTEP, pursuit_run

from deploy.metrics import fit_circle
from deploy.toml_writer import toml_text
from robot_agent.params import ControllerParams
from world_sim.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "deploy" / "scenarios"
PAPER = ("open", "cylinder", "wall", "clutter")

# Section III's limit cycle for v̄ = 0.1 m/s, k = 0.2: on the cycle the pursuer's bearing
# error is half the π/2 arc between the robots, so ω = kπ/4 and R = v̄/ω; the chord
# between two points π/2 apart on the circle is √2 R.
V_BAR, GAIN = 0.1, 0.2
CYCLE_RADIUS = V_BAR / (GAIN * math.pi / 4)  # 0.637 m
CYCLE_SEPARATION = math.sqrt(2) * CYCLE_RADIUS  # 0.900 m


def tracks(out: Path) -> dict[str, dict[str, np.ndarray]]:
    data = np.load(out / "tracks.npz")
    robots: dict[str, dict[str, np.ndarray]] = {}
    for key in data.files:
        robot, field = key.split("/", 1)
        robots.setdefault(robot, {})[field] = data[key]
    return robots


def window(track: dict[str, np.ndarray], start: float, end: float = math.inf) -> np.ndarray:
    t = track["time"]
    return track["torso_xy"][(t >= start) & (t <= end)]


def sweep(points: np.ndarray, centre: np.ndarray) -> float:
    """Signed angle (rad) swept about ``centre`` along the points."""
    angles = np.unwrap(np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0]))
    return float(angles[-1] - angles[0])


def no_fall_no_contact(summary: dict) -> None:
    for name, robot in summary["robots"].items():
        assert not robot["fell"], name
        assert robot["obstacle_contacts"] == 0, (name, robot["min_obstacle_clearance_m"])


@pytest.mark.parametrize("name", PAPER + ("two-pursuers",))
def test_each_scenario_controller_table_is_valid_for_the_agents(name):
    """The agents validate [controller] only when they start: check it here, without a run,
    and check it is the paper's Section V set: the defaults, with the paper's own rules for
    going round obstacles."""
    scenario = load_scenario(SCENARIOS / f"{name}.toml")
    params = ControllerParams.from_mapping(dict(scenario.controller), name)
    paper = ControllerParams().with_overrides({"velocity": {"evasion_side": "paper"},
                                               "footsteps": {"avoidance_side": "paper"}})
    assert params == paper  # every Section V scenario runs the paper's values and rules
    assert params.footsteps.theta_max == pytest.approx(math.pi / 16)


def test_open_converges_to_one_limit_cycle_unicycle(tmp_path):
    """Unicycle templates, 50 s: the cycle is reached within about 30 s (time constant
    1/k = 5 s; a 40 s run still fitted 0.621 m), the summary fits it over the last third
    (33-50 s). The template integrates
    (1)-(2) exactly, so the fit matches Section III's cycle to the 10 ms sampling: 2 %
    on radius and separation, 0.05 rad on the relative heading (a 120 s run gave
    0.6366 m, 0.9003 m, 1.5708 rad)."""
    summary = pursuit_run(tmp_path, "--scenario", "open", "--fidelity", "unicycle", "--duration", "50")
    assert summary["end"] == "duration" and not summary["captured"]
    cycle = summary["limit_cycle"]
    assert cycle is not None, "no circular limit cycle in the last third"
    print(f"\nopen/unicycle limit cycle: radius {cycle['radius_m']} m, separation {cycle['separation_m']} m, "
          f"relative heading {cycle['relative_heading_rad']} rad, residual {cycle['residual_m']} m")
    assert cycle["radius_m"] == pytest.approx(CYCLE_RADIUS, rel=0.02)
    assert cycle["separation_m"] == pytest.approx(CYCLE_SEPARATION, rel=0.02)
    assert cycle["relative_heading_rad"] == pytest.approx(math.pi / 2, abs=0.05)
    assert cycle["residual_m"] < 0.01
    # Same speed: both walked v̄ all along once the evader started (at about 2 s).
    red, blue = summary["robots"]["red"], summary["robots"]["blue"]
    assert red["path_length_m"] / 50 == pytest.approx(V_BAR, rel=0.02)
    assert blue["path_length_m"] / (50 - blue["evading_since_s"]) == pytest.approx(V_BAR, rel=0.02)


def test_cylinder_robots_settle_on_a_cycle_around_the_obstacle_lip(tmp_path):
    """LIP walkers, 50 s (1.3 laps): over the last 20 s both robots circle the cylinder
    (the swept angle about its centre, counter-clockwise as the evader turns), the fitted
    cycle encloses it, and nobody touches it or is caught."""
    summary = pursuit_run(tmp_path, "--scenario", "cylinder", "--fidelity", "lip", "--duration", "50",
                          timeout=240.0)
    assert summary["end"] == "duration" and not summary["captured"]
    no_fall_no_contact(summary)
    problems = cycle_around_cylinder(tmp_path, 30.0, 50.0)
    print(f"\ncylinder/lip: {CHECKS[-1]}, min distance {summary['min_distance_m']} m, clearance "
          f"{[r['min_obstacle_clearance_m'] for r in summary['robots'].values()]}")
    assert not problems, problems


CHECKS: list[str] = []  # what the last criterion measured, for the messages


def cycle_around_cylinder(out: Path, start: float, end: float) -> list[str]:
    """Problems with "the robots settle on a cycle around the cylinder" over [start, end]:
    each robot sweeps counter-clockwise about the cylinder's centre (20 s at 0.1 m/s on a
    0.6 m circle is 3.3 rad: at least half of that per 20 s), and the circle fitted to both
    tracks encloses the cylinder."""
    cylinder = load_scenario(SCENARIOS / "cylinder.toml").obstacles[0]
    centre = np.array([cylinder.x, cylinder.y])
    robots = tracks(out)
    problems = []
    for name in ("red", "blue"):
        swept = sweep(window(robots[name], start, end), centre)
        if swept < (end - start) / 20.0 * math.pi / 2:
            problems.append(f"{name} swept only {swept:.2f} rad about the cylinder")
    fitted_centre, radius, _ = fit_circle(np.vstack([window(robots[n], start, end) for n in ("red", "blue")]))
    offset = float(np.linalg.norm(fitted_centre - centre))
    CHECKS.append(f"cycle radius {radius:.3f} m, centre {offset:.3f} m from the cylinder's")
    if radius <= offset + cylinder.radius:
        problems.append("the cylinder is not inside the cycle: " + CHECKS[-1])
    return problems


def test_wall_pushes_the_cycle_away_lip(tmp_path):
    """LIP walkers, 80 s. Without the wall the cycle from this start is centred near
    x = -0.1 (`open`, unicycle and lip alike); the wall's face is at x = 0.6. Driven away:
    over the last lap (40-80 s) the cycle's centre is at least 0.1 m further from the wall
    than the wall-free cycle's, and the robots' closest approach to the wall in the last
    20 s is no closer than in the 20 s before (not coming back)."""
    summary = pursuit_run(tmp_path, "--scenario", "wall", "--fidelity", "lip", "--duration", "80", timeout=300.0)
    assert summary["end"] == "duration" and not summary["captured"]
    no_fall_no_contact(summary)
    problems = driven_from_wall(tmp_path, 80.0)
    print(f"\nwall/lip: {CHECKS[-1]}")
    assert not problems, problems


def driven_from_wall(out: Path, end: float) -> list[str]:
    """Problems with "driven away from the wall", judged over the last lap (40 s) before
    ``end``: the cycle's centre is at least 0.1 m further from the wall than the wall-free
    cycle's (x = -0.1, `open`), and the closest approach to the wall in the last 20 s is
    no closer than in the 20 s before."""
    wall = load_scenario(SCENARIOS / "wall.toml").obstacles[0]
    face = wall.x - wall.half_x
    robots = tracks(out)
    both = lambda a, b: np.vstack([window(robots[n], a, b) for n in ("red", "blue")])  # noqa: E731
    centre_x = float(fit_circle(both(end - 40.0, end))[0][0])
    before = float(np.min(face - both(end - 40.0, end - 20.0)[:, 0]))
    after = float(np.min(face - both(end - 20.0, end)[:, 0]))
    CHECKS.append(f"cycle centre x {centre_x:.3f} (wall-free about -0.1), closest torso to the wall "
                  f"{before:.3f} m then {after:.3f} m (last 40 s, by 20 s)")
    problems = []
    if face - centre_x < face + 0.1 + 0.1:
        problems.append("the cycle is not pushed away: " + CHECKS[-1])
    if after < before - 0.01:
        problems.append("coming back to the wall: " + CHECKS[-1])
    return problems


@pytest.fixture(scope="module")
def clutter_lip_run(tmp_path_factory) -> tuple[Path, dict]:
    """`clutter` at lip for 45 s in exact lockstep: judged by the clutter test, and the
    reference of the frame-invariance test (its first 20 s)."""
    out = tmp_path_factory.mktemp("clutter-lip")
    summary = pursuit_run(out, "--scenario", "clutter", "--fidelity", "lip", "--duration", "45", *EXACT_LOCKSTEP,
                          timeout=240.0)
    return out, summary


def test_clutter_evader_is_never_caught_lip(clutter_lip_run):
    """LIP walkers, 45 s among five obstacles (the 120 s run is the MuJoCo acceptance's): no
    capture, no contact, and the robots did pass near obstacles (the scenario is not
    trivially wide)."""
    _, summary = clutter_lip_run
    assert summary["end"] == "duration" and not summary["captured"]
    no_fall_no_contact(summary)
    clearances = [r["min_obstacle_clearance_m"] for r in summary["robots"].values()]
    print(f"\nclutter/lip: min distance {summary['min_distance_m']} m, clearances {clearances}")
    assert summary["min_distance_m"] > summary_capture_radius("clutter")
    assert min(clearances) < 0.5  # an obstacle came within half a metre of a robot's body


def test_on_path_the_evader_goes_round_the_obstacle_in_its_way_and_is_not_caught_lip(tmp_path):
    """`on-path`: the cylinder stands on the open-field cycle, where the evader meets it on
    its first lap walking backwards (with the paper's rules alone it was cornered there).
    60 s of lip, lockstep, in one process: no capture, no fall, no contact, and the evader
    did pass the cylinder closely (the obstacle was in its way)."""
    summary = pursuit_run(tmp_path, "--scenario", "on-path", "--fidelity", "lip", "--duration", "60", "--in-process")
    assert summary["end"] == "duration" and not summary["captured"], summary["events"]
    no_fall_no_contact(summary)
    evader = summary["robots"]["blue"]
    print(f"\non-path/lip: min distance {summary['min_distance_m']} m, evader clearance "
          f"{evader['min_obstacle_clearance_m']} m, evading from {evader['evading_since_s']} s")
    assert evader["evading_since_s"] is not None and evader["path_length_m"] > 3.0
    assert evader["min_obstacle_clearance_m"] < 0.4
    assert summary["min_distance_m"] > summary_capture_radius("on-path")


def summary_capture_radius(name: str) -> float:
    return load_scenario(SCENARIOS / f"{name}.toml").capture_radius_m


def test_frame_invariance_a_moved_world_gives_the_moved_motion_lip(clutter_lip_run, tmp_path):
    """`clutter` moved rigidly (rotated 2 rad about the origin, shifted by (3, -2)) and run
    again with the same seed, lockstep: every robot's torso track is the first run's,
    moved. Sensing is local (range and bearing in the robot's frame), so the agents see
    the same numbers up to float rounding of the moved poses (1e-14 m). Both runs use a
    5 s lockstep deadline: with the default 100 ms a loaded machine makes an agent late
    now and then, the world then steps with its previous command, and the runs part
    (measured that way: 0.6-4.7 mm, headings up to 0.025 rad). With no late command the
    rest is rounding, through OSQP's iteration-capped solves: measured 4e-11 m and
    3e-11 rad; asserted within 1e-6 (m, rad), leaving room for another machine's libm."""
    reference, first_summary = clutter_lip_run
    for name, robot in first_summary["robots"].items():
        assert robot["late_commands"] == 0 and robot["missed_commands"] == 0, name
    dx, dy, dyaw = 3.0, -2.0, 2.0
    moved = load_scenario(SCENARIOS / "clutter.toml").transformed(dx, dy, dyaw)
    data = tomllib.loads((SCENARIOS / "clutter.toml").read_text())
    for table, items in (("robots", moved.robots), ("obstacles", moved.obstacles)):
        for raw, item in zip(data[table], items):
            raw.update(x=item.x, y=item.y, yaw=item.yaw)
    path = tmp_path / "clutter-moved.toml"
    path.write_text(toml_text(data))
    out = tmp_path / "run"
    summary = pursuit_run(out, "--scenario", str(path), "--fidelity", "lip", "--duration", "20",
                          *EXACT_LOCKSTEP, timeout=150.0)
    assert summary["end"] == "duration"
    for name, robot in summary["robots"].items():  # else the world used an older command: runs differ
        assert robot["late_commands"] == 0 and robot["missed_commands"] == 0, name
    first, second = tracks(reference), tracks(out)
    rotation = np.array([[math.cos(dyaw), -math.sin(dyaw)], [math.sin(dyaw), math.cos(dyaw)]])
    worst = {}
    for name, track in second.items():
        original = first[name]
        # The same world ticks of both runs (the launcher may join a tick late).
        common, i, j = np.intersect1d(np.round(original["time"] / 0.01), np.round(track["time"] / 0.01),
                                      return_indices=True)
        assert len(common) > 0.95 * len(track["time"]), name
        expected = original["torso_xy"][i] @ rotation.T + [dx, dy]
        worst[name] = float(np.max(np.linalg.norm(track["torso_xy"][j] - expected, axis=1)))
        heading = np.abs(np.angle(np.exp(1j * (track["yaw"][j] - original["yaw"][i] - dyaw))))
        print(f"\nframe invariance (clutter, lip, 20 s), {name}: torso within {worst[name]:.2e} m, heading "
              f"within {heading.max():.2e} rad")
        assert heading.max() < 1e-6, name
    assert max(worst.values()) < 1e-6, worst


def test_two_pursuers_three_agents_and_named_pairs(tmp_path):
    """Three agents (two pursuers, one evader), unicycle, 20 s: every robot moved, the summary
    holds one entry per pursuer-evader pair naming both, and the overall minimum distance
    is the smallest of the pairs'. A capture may end it (two pursuers can corner the
    evader): then the event names the pursuer that caught it."""
    summary = pursuit_run(tmp_path, "--scenario", "two-pursuers", "--fidelity", "unicycle", "--duration", "20",
                          timeout=180.0)
    robots = summary["robots"]
    assert {name: r["role"] for name, r in robots.items()} == {"red": "pursuer", "green": "pursuer",
                                                                "blue": "evader"}
    for name, robot in robots.items():
        assert not robot["fell"] and robot["path_length_m"] > 0.5, name
        assert robot["agent"]["ticks"] > 0
    pairs = summary["pairs"]
    assert sorted((p["pursuer"], p["evader"]) for p in pairs) == [("green", "blue"), ("red", "blue")]
    assert summary["min_distance_m"] == pytest.approx(min(p["min_distance_m"] for p in pairs))
    print(f"\ntwo-pursuers/unicycle: end {summary['end']} at {summary['sim_time_s']} s, pairs {pairs}")
    if summary["captured"]:
        capture = next(e for e in summary["events"] if e["kind"] == "capture")
        assert capture["robot"] == "blue" and ("red caught" in capture["detail"] or "green caught" in capture["detail"])
    else:
        assert summary["end"] == "duration"


# The limit cycle the MuJoCo runs must keep to, about Section III's (radius 0.637 m,
# separation 0.900 m, relative heading π/2). Measured in 120 s runs of the four scenarios
# (README): radius 0.636-0.659 m (+3.5 % at most), separation 0.905-0.948 m (+5.3 %),
# relative heading 1.595-1.604 rad (+0.034): the NAO walks a little under v̄ and its torso
# sways. The bounds leave about twice those deviations.
MUJOCO_CYCLE_BOUNDS = {"radius": 0.08, "separation": 0.10, "relative_heading_rad": 0.07}


@pytest.mark.parametrize("name", PAPER)
def test_mujoco_scenario(name, tmp_path):
    """The acceptance of the paper's scenarios with two walking NAOs in MuJoCo, 120 s,
    lockstep: nobody falls or touches an obstacle (the physics' contacts; clearance > 0),
    the evader is never caught, the robots settle on a limit cycle within
    `MUJOCO_CYCLE_BOUNDS` of Section III's; in `cylinder` that cycle goes round the cylinder
    over the last 40 s, in `wall` it is pushed away from the wall."""
    summary = pursuit_run(tmp_path, "--scenario", name, "--fidelity", "mujoco", "--duration", "120",
                          *EXACT_LOCKSTEP, timeout=850.0)
    cycle = summary["limit_cycle"]
    clearances = {n: r["min_obstacle_clearance_m"] for n, r in summary["robots"].items()}
    print(f"\n{name}/mujoco: end {summary['end']}, min distance {summary['min_distance_m']} m, clearance "
          f"{clearances}, cycle {cycle and (cycle['radius_m'], cycle['separation_m'], cycle['relative_heading_rad'])}, "
          f"{summary['wall_time_s']} s of wall time")
    assert summary["end"] == "duration" and summary["failure"] is None
    assert all(code == 0 for code in summary["exit_codes"].values()), summary["exit_codes"]
    no_fall_no_contact(summary)
    if name != "open":
        assert all(c is not None and c > 0.0 for c in clearances.values()), clearances
    assert not summary["captured"] and summary["min_distance_m"] > summary_capture_radius(name)
    assert cycle is not None, "no circular limit cycle in the last third"
    assert cycle["radius_m"] == pytest.approx(CYCLE_RADIUS, rel=MUJOCO_CYCLE_BOUNDS["radius"])
    assert cycle["separation_m"] == pytest.approx(CYCLE_SEPARATION, rel=MUJOCO_CYCLE_BOUNDS["separation"])
    assert cycle["relative_heading_rad"] == pytest.approx(math.pi / 2, abs=MUJOCO_CYCLE_BOUNDS["relative_heading_rad"])
    problems = []
    if name == "cylinder":
        problems = cycle_around_cylinder(tmp_path, 80.0, 120.0)
    if name == "wall":
        problems = driven_from_wall(tmp_path, 120.0)
    assert not problems, problems
