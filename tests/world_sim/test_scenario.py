"""Scenario files: the shipped ones load, every malformed field is named, the controller
table passes untouched, and `transformed` moves the whole world rigidly."""

import copy
import math
import re
from pathlib import Path

import pytest

from deploy.toml_writer import toml_text
from messages import nao
from messages.angles import FULL_CIRCLE
from robot_agent.params import ControllerParams
from world_sim.scenario import START_MARGIN_M, ScenarioError, load_scenario, scenario_from_mapping

SCENARIOS = Path(__file__).resolve().parents[2] / "deploy" / "scenarios"

GOOD = {
    "name": "test", "duration_s": 2.0, "seed": 5, "capture_radius_m": 0.3,
    "obstacles": [{"kind": "cylinder", "x": 1.0, "y": 0.5, "radius": 0.3},
                  {"kind": "box", "x": -1.0, "y": 1.0, "yaw": 0.4, "half_x": 0.5, "half_y": 0.1, "height": 0.8}],
    "robots": [{"name": "red", "role": "pursuer", "x": -1.0, "y": 0.0},
               {"name": "blue", "role": "evader", "x": 0.5, "y": -0.5, "yaw": 3.0, "field_of_view_rad": 1.5}],
    "sensing": {"field_of_view_rad": {"pursuer": 3.0}, "max_range_m": 1.5, "bearing_noise_std_rad": 0.01},
    "controller": {"velocity": {"v_bar": 0.1, "whatever": [1, 2]}},
}


def broken(change):
    data = copy.deepcopy(GOOD)
    change(data)
    return data


def test_shipped_scenarios_load():
    cylinder = load_scenario(SCENARIOS / "cylinder.toml")
    assert cylinder.name == "cylinder" and cylinder.control_period_s == 0.01
    assert [o.kind for o in cylinder.obstacles] == ["cylinder"] and cylinder.obstacles[0].radius == pytest.approx(0.25)
    assert {r.role for r in cylinder.robots} == {"pursuer", "evader"}
    assert cylinder.controller["velocity"]["v_bar"] == 0.1
    open_field = load_scenario(SCENARIOS / "open.toml")
    assert open_field.obstacles == () and open_field.field_of_view("blue") == pytest.approx(FULL_CIRCLE)


SHIPPED = ("open", "cylinder", "wall", "clutter", "two-pursuers")


@pytest.mark.parametrize("name", SHIPPED)
def test_every_pursuit_evasion_scenario_is_the_acceptance_episode(name):
    """Section V's set-up: 120 s, 100 Hz, the paper's v̄ and k, at least one robot of each
    role, and the pursuer starting outside the evader's safety area but headed at it."""
    s = load_scenario(SCENARIOS / f"{name}.toml")
    assert s.name == name and s.duration_s == 120.0 and s.control_period_s == 0.01
    assert s.capture_radius_m >= 0.25  # not below two torsos touching
    assert s.controller["velocity"]["v_bar"] == 0.1 and s.controller["velocity"]["k"] == 0.2
    safety = ControllerParams.from_mapping(dict(s.controller)).velocity.safety_radius
    evaders = [r for r in s.robots if r.role == "evader"]
    pursuers = [r for r in s.robots if r.role == "pursuer"]
    assert evaders and pursuers
    for p in pursuers:
        e = min(evaders, key=lambda e: math.hypot(e.x - p.x, e.y - p.y))
        assert math.hypot(e.x - p.x, e.y - p.y) > safety
        aim = math.atan2(e.y - p.y, e.x - p.x)
        assert abs(math.remainder(aim - p.yaw, 2 * math.pi)) < 1e-6  # headed for collision


def _mutations(data):
    """(description, change, message) per kind of mistake, for this file's content."""
    second = data["robots"][1]["name"]
    yield "wrong type", lambda d: d.update(duration_s="120"), r"^duration_s: expected a number, got str"
    yield "wrong type in a robot", lambda d: d["robots"][1].update(yaw="pi"), r"^robots\[1\]\.yaw: expected a number"
    yield "unknown key", lambda d: d["robots"][0].update(heading=0.0), r"^robots\[0\]\.heading: unknown key"
    yield "unknown sensing key", lambda d: d["sensing"].update(fov=1.0), r"^sensing\.fov: unknown key"
    yield "duplicate names", lambda d: d["robots"][0].update(name=second), rf"^robots\[1\]\.name: '{second}' is not unique"
    if data.get("obstacles"):
        def into_obstacle(d):
            o = d["obstacles"][-1]
            d["robots"][0].update(x=o["x"], y=o["y"])
        yield "robot inside an obstacle", into_obstacle, rf"^robots\[0\]: starts inside obstacles\[{len(data['obstacles']) - 1}\]"


@pytest.mark.parametrize("name", SHIPPED + ("wall-walk",))
def test_mutations_of_every_shipped_file_are_named(name, tmp_path):
    """Each shipped file, broken in a few typical ways and loaded from disk: the error names
    the file and the field."""
    import tomllib
    data = tomllib.loads((SCENARIOS / f"{name}.toml").read_text())
    if len(data["robots"]) < 2:  # the one-robot walking scene: a second robot to duplicate
        data["robots"].append({"name": "blue", "role": "evader", "x": -3.0, "y": 0.0})
    path = tmp_path / f"{name}.toml"
    path.write_text(toml_text(data))
    load_scenario(path)  # unbroken, the re-written file loads: the errors below are the mutations'
    for what, change, message in _mutations(data):
        mutated = copy.deepcopy(data)
        change(mutated)
        path = tmp_path / f"{name}.toml"
        path.write_text(toml_text(mutated))
        with pytest.raises(ScenarioError, match=message.replace("^", rf"^{re.escape(str(path))}: ")):
            load_scenario(path)


def test_fields_defaults_and_field_of_view_by_role_and_robot():
    s = scenario_from_mapping(GOOD)
    assert s.control_period_s == 0.01 and s.n_ticks == 200 and s.noise_seed == 5
    assert s.field_of_view("red") == 3.0  # its role's
    assert s.field_of_view("blue") == 1.5  # its own beats the evaders' default of 2π
    assert s.sensing.line_of_sight_rate_hz is None and s.sensing.range_noise_std_m == 0.0
    assert s.obstacles[1].height == 0.8 and s.obstacles[0].height == 0.5
    assert s.controller == GOOD["controller"] and s.controller is not GOOD["controller"]
    one_number = scenario_from_mapping(broken(lambda d: d["sensing"].update(field_of_view_rad=6.2832)))
    assert one_number.field_of_view("red") == FULL_CIRCLE  # written 6.2832, clamped to 2π
    assert scenario_from_mapping(broken(lambda d: d.pop("sensing"))).sensing.max_range_m == 2.0


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(colour="red"), r"^colour: unknown key"),
    (lambda d: d["robots"][1].update(rol="evader"), r"^robots\[1\]\.rol: unknown key"),
    (lambda d: d["robots"][0].update(role="hunter"), r"robots\[0\]\.role: 'hunter' is not one of"),
    (lambda d: d["robots"][0].update(x="1"), r"robots\[0\]\.x: expected a number, got str"),
    (lambda d: d["robots"][0].update(name="red/1"), r"robots\[0\]\.name: bad name"),
    (lambda d: d["robots"][1].update(name="red"), r"robots\[1\]\.name: 'red' is not unique"),
    (lambda d: d["robots"][0].pop("y"), r"robots\[0\]\.y: missing"),
    (lambda d: d.update(robots=[]), r"robots: must hold at least one"),
    (lambda d: d.update(duration_s=-1), r"duration_s: must be positive"),
    (lambda d: d.update(duration_s=True), r"duration_s: expected a number, got bool"),
    (lambda d: d.update(seed=1.5), r"seed: expected an integer"),
    (lambda d: d.update(name=""), r"name: must not be empty"),
    (lambda d: d["obstacles"][0].update(kind="sphere"), r"obstacles\[0\]\.kind: 'sphere' is not one of"),
    (lambda d: d["obstacles"][0].update(half_x=0.2), r"obstacles\[0\]\.half_x: unknown key"),
    (lambda d: d["obstacles"][1].pop("half_y"), r"obstacles\[1\]\.half_y: missing"),
    (lambda d: d["obstacles"][0].update(radius=0), r"obstacles\[0\]\.radius: must be positive"),
    (lambda d: d["sensing"].update(field_of_view_rad={"hunter": 1.0}), r"sensing\.field_of_view_rad\.hunter: unknown key"),
    (lambda d: d["sensing"].update(field_of_view_rad=7.0), r"sensing\.field_of_view_rad: must be <= 6\.28"),
    (lambda d: d["sensing"].update(line_of_sight_rate_hz=500.0), r"line_of_sight_rate_hz: .* faster than the control rate"),
    (lambda d: d["sensing"].update(range_noise_std_m=-0.1), r"sensing\.range_noise_std_m: must be >= 0"),
    (lambda d: d["sensing"].update(max_range=1.0), r"sensing\.max_range: unknown key"),
    (lambda d: d.update(controller=3), r"controller: expected a table"),
    (lambda d: d["robots"][0].update(x=1.0, y=0.5), r"robots\[0\]: starts inside obstacles\[0\]"),
    (lambda d: (d.update(capture_radius_m=0.5), d["robots"][0].update(x=0.5, y=-0.1)),
     r"red and blue start within capture_radius_m"),
    (lambda d: d.update(obstacles={"kind": "box"}), r"obstacles: expected an array of tables"),
])
def test_a_bad_field_is_named(change, message):
    with pytest.raises(ScenarioError, match=message):
        scenario_from_mapping(broken(change))


def test_a_bad_file_is_named(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(ScenarioError, match=r"bad\.toml: not valid TOML"):
        load_scenario(bad)
    typo = tmp_path / "typo.toml"
    typo.write_text('name = "x"\nduration_s = 1.0\ncapture_radius_m = 0.3\n'
                    '[[robots]]\nname = "red"\nrole = "pursuer"\nx = 0\ny = 0\nheading = 1\n')
    with pytest.raises(ScenarioError, match=r"typo\.toml: robots\[0\]\.heading: unknown key"):
        load_scenario(typo)


def test_transformed_moves_everything_rigidly():
    s = scenario_from_mapping(GOOD)
    t = s.transformed(2.0, -1.0, math.pi / 2)
    red, blue = t.robot("red"), t.robot("blue")
    # (-1, 0) turned a quarter to (0, -1), then shifted by (2, -1).
    assert (red.x, red.y, red.yaw) == pytest.approx((2.0, -2.0, math.pi / 2))
    assert blue.yaw == pytest.approx(3.0 + math.pi / 2 - 2 * math.pi)
    assert (t.obstacles[1].x, t.obstacles[1].y, t.obstacles[1].yaw) == pytest.approx((1.0, -2.0, 0.4 + math.pi / 2))
    assert t.obstacles[0].radius == s.obstacles[0].radius and t.controller == s.controller
    before = math.hypot(s.robots[0].x - s.obstacles[0].x, s.robots[0].y - s.obstacles[0].y)
    after = math.hypot(red.x - t.obstacles[0].x, red.y - t.obstacles[0].y)
    assert after == pytest.approx(before)
    back = t.transformed(-2.0, 1.0, 0.0).transformed(0.0, 0.0, -math.pi / 2)  # undoes it
    for a, b in zip(back.robots, s.robots):
        assert (a.x, a.y, math.cos(a.yaw), math.sin(a.yaw)) == pytest.approx((b.x, b.y, math.cos(b.yaw), math.sin(b.yaw)))


def _written(tmp_path, data, name="start.toml"):
    path = tmp_path / name
    path.write_text(toml_text(data))
    return path


def test_a_cylinder_on_a_robots_body_is_refused_before_it_falls(tmp_path):
    """The cylinder's surface 0.05 m from red's torso (its centre 0.30 m away, radius 0.25):
    the torso point is outside it, but the robot's arms and feet are not."""
    data = broken(lambda d: d.update(obstacles=[{"kind": "cylinder", "x": -0.7, "y": 0.0, "radius": 0.25}]))
    path = _written(tmp_path, data)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    text = str(err.value)
    assert text.startswith(f"{path}: robots[0]: its body (radius {nao.FOOTPRINT_RADIUS:g} m about the torso) "
                           f"starts 0.050 m from obstacles[0]"), text
    assert f"keep at least {nao.FOOTPRINT_RADIUS + START_MARGIN_M:.3f} m" in text


def test_a_box_corner_near_a_robot_is_measured_to_its_outline(tmp_path):
    # A box turned by 45°: its corner points at blue (0.5, -0.5), 0.18 m away.
    half = 0.2
    corner_reach = half * math.sqrt(2)
    data = broken(lambda d: d.update(obstacles=[{"kind": "box", "x": 0.5 + 0.18 + corner_reach, "y": -0.5,
                                                 "yaw": math.pi / 4, "half_x": half, "half_y": half}]))
    with pytest.raises(ScenarioError, match=r"robots\[1\]: its body .* starts 0\.180 m from obstacles\[0\]"):
        load_scenario(_written(tmp_path, data))
    data["obstacles"][0]["x"] += 0.03  # 0.21 m: clear of the body and its margin
    assert len(load_scenario(_written(tmp_path, data)).obstacles) == 1


def test_two_robots_bodies_must_not_overlap_at_the_start(tmp_path):
    clear = 2 * nao.FOOTPRINT_RADIUS + START_MARGIN_M
    data = broken(lambda d: d["robots"].append({"name": "green", "role": "pursuer", "x": 0.5, "y": -0.5 + 0.3}))
    path = _written(tmp_path, data)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert str(err.value) == (
        f"{path}: robots[2]: its body (radius {nao.FOOTPRINT_RADIUS:g} m about the torso) starts 0.300 m from "
        f"robots[1]'s (torso to torso); keep at least {clear:.3f} m (two bodies and a {START_MARGIN_M:g} m margin)")
    data["robots"][2]["y"] = -0.5 + clear + 1e-6
    assert [r.name for r in load_scenario(_written(tmp_path, data)).robots] == ["red", "blue", "green"]

