"""The scene builder: robots with prefixes at their placements, obstacles, collision
classes, handles and foot sensing."""

import math

import mujoco
import numpy as np
import pytest

from messages import nao
from messages.robot import FOOT_NAMES, FSR_NAMES, JOINT_NAMES
from world_sim.contacts import foot_pressures, fsr_distribution, fsr_values
from world_sim.scene import (
    FLOOR_GEOM, Obstacle, RobotHandles, RobotPlacement, all_robot_handles, build_scene, initial_data, robot_names,
)

ROBOTS = [RobotPlacement("red", 0.0, 0.0, 0.3), RobotPlacement("blue", 1.2, -0.4, -2.5)]
OBSTACLES = [Obstacle("cylinder", 0.6, 0.5, radius=0.1, height=0.4), Obstacle("box", -0.7, 0.3, 0.5, half_x=0.2, half_y=0.1)]


@pytest.fixture(scope="module")
def scene():
    model = build_scene(ROBOTS, OBSTACLES)
    return model, initial_data(model), all_robot_handles(model)


def yaw_of(quat_wxyz) -> float:
    w, x, y, z = quat_wxyz
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def can_collide(model, g1: int, g2: int) -> bool:
    return bool(model.geom_contype[g1] & model.geom_conaffinity[g2] or model.geom_contype[g2] & model.geom_conaffinity[g1])


def test_names_are_prefixed_and_unique(scene):
    model, _, handles = scene
    assert robot_names(model) == ["red", "blue"] and list(handles) == ["red", "blue"]
    assert model.joint("red/LKneePitch").id != model.joint("blue/LKneePitch").id
    assert model.actuator("blue/pos_LKneePitch").id >= 0 and model.site("red/left_sole").id >= 0
    for kind, count in [(mujoco.mjtObj.mjOBJ_BODY, model.nbody), (mujoco.mjtObj.mjOBJ_JOINT, model.njnt),
                        (mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu), (mujoco.mjtObj.mjOBJ_SENSOR, model.nsensor),
                        (mujoco.mjtObj.mjOBJ_SITE, model.nsite), (mujoco.mjtObj.mjOBJ_GEOM, model.ngeom)]:
        names = [mujoco.mj_id2name(model, kind, i) for i in range(count)]
        named = [n for n in names if n]
        assert len(named) == len(set(named)), kind
    assert model.nu == 2 * 2 * len(JOINT_NAMES) and model.neq == 2


def test_floor_comes_first_and_obstacles_are_static(scene):
    model, _, _ = scene
    assert model.geom(0).name == FLOOR_GEOM and model.geom_bodyid[0] == 0
    cylinder, box = model.geom("obstacle/0"), model.geom("obstacle/1")
    assert model.geom_bodyid[cylinder.id] == 0 and model.geom_bodyid[box.id] == 0
    assert cylinder.type[0] == mujoco.mjtGeom.mjGEOM_CYLINDER and box.type[0] == mujoco.mjtGeom.mjGEOM_BOX
    np.testing.assert_allclose(cylinder.size[:2], [0.1, 0.2])
    np.testing.assert_allclose(cylinder.pos, [0.6, 0.5, 0.2])
    np.testing.assert_allclose(box.size, [0.2, 0.1, 0.25])  # default height 0.5
    assert yaw_of(box.quat) == pytest.approx(0.5)


def test_robots_start_standing_at_their_placements(scene):
    model, data, handles = scene
    for placement in ROBOTS:
        h = handles[placement.name]
        torso = data.xpos[h.torso_body]
        assert torso[:2] == pytest.approx([placement.x, placement.y], abs=1e-12)
        assert yaw_of(data.xquat[h.torso_body]) == pytest.approx(placement.yaw, abs=1e-12)
        expected = list(nao.stand_pose())
        np.testing.assert_allclose(h.joint_positions(data), expected)
        np.testing.assert_allclose(data.ctrl[h.position_actuators], expected)
        np.testing.assert_allclose(data.ctrl[h.velocity_actuators], 0.0)
        for site in h.sole_sites:
            assert data.site_xpos[site][2] == pytest.approx(0.0, abs=1e-7)


def test_attached_robots_keep_the_model_units(scene):
    model, _, _ = scene
    alone = mujoco.MjModel.from_xml_path(str(nao.MODEL_PATH))
    for name in ("LKneePitch", "RShoulderRoll", "HeadPitch"):
        np.testing.assert_allclose(model.joint(f"blue/{name}").range, alone.joint(name).range)
    torso = model.body("red/torso").id
    assert model.body_subtreemass[torso] == pytest.approx(alone.body_subtreemass[1])
    assert model.opt.timestep == alone.opt.timestep and model.opt.cone == alone.opt.cone


def test_collision_classes(scene):
    model, _, handles = scene
    red, blue = handles["red"], handles["blue"]
    left, right = red.sole_geoms
    body_geoms = {name: [g for g in range(model.ngeom) if model.geom_contype[g] and model.body(model.geom_bodyid[g]).name == name]
                  for name in ("red/LTibia", "red/RThigh", "red/LHand", "red/torso", "blue/torso", "blue/RFoot")}
    assert can_collide(model, left, right)  # feet touching each other must show
    assert not can_collide(model, left, body_geoms["red/LTibia"][0])
    assert not can_collide(model, body_geoms["red/LHand"][0], body_geoms["red/RThigh"][0])
    assert can_collide(model, body_geoms["red/torso"][0], body_geoms["blue/torso"][0])
    assert can_collide(model, left, blue.sole_geoms[1])
    for g in (left, right, *blue.sole_geoms, body_geoms["red/LTibia"][0], body_geoms["blue/torso"][0]):
        assert can_collide(model, 0, g) and can_collide(model, model.geom("obstacle/0").id, g)
    visual = [g for g in range(model.ngeom) if not model.geom_contype[g]]
    assert visual and all(not model.geom_conaffinity[g] for g in visual)


def test_standing_pair_reports_weight_on_fsrs(scene):
    model, _, _ = scene
    data = initial_data(model)
    for _ in range(500):
        mujoco.mj_step(model, data)
    for name, h in all_robot_handles(model).items():
        weight = model.body_subtreemass[h.torso_body] * -model.opt.gravity[2]
        pressures = foot_pressures(data, h)
        assert sum(p.normal_force for p in pressures.values()) == pytest.approx(weight, rel=0.05)
        for foot, p in pressures.items():
            assert p.in_contact and p.fsr.min() >= 0
            assert p.fsr.sum() == pytest.approx(p.normal_force)
            points = np.asarray(nao.FSR_POSITIONS[foot])
            np.testing.assert_allclose(p.fsr @ points / p.fsr.sum(), p.cop_sole, atol=1e-9)
            x_min, x_max, y_min, y_max = nao.sole_rectangle(foot)
            assert x_min < p.cop_sole[0] < x_max and y_min < p.cop_sole[1] < y_max
        assert fsr_values(data, h).shape == (len(FSR_NAMES),)
        up = np.zeros(3)
        mujoco.mju_rotVecQuat(up, np.array([0.0, 0.0, 1.0]), h.orientation(data))
        assert up[2] > math.cos(math.radians(2))  # torso upright whatever its yaw
        assert h.accelerometer(data)[2] == pytest.approx(9.81, abs=0.2)  # standing still: specific force is +g


def test_commands_reach_the_servos_and_the_hip_yaw_pitch_pair_moves_as_one(scene):
    model, _, handles = scene
    data = initial_data(model)
    h = handles["blue"]
    head, hip = JOINT_NAMES.index("HeadYaw"), JOINT_NAMES.index("LHipYawPitch")
    stand = h.joint_positions(data).copy()
    worst_coupling = 0.0
    for k in range(500):  # swing the hip yaw-pitch out and back over a second while standing
        phase = math.pi * k / 500
        targets, rates = stand.copy(), np.zeros(len(JOINT_NAMES))
        targets[head] = 0.4
        targets[hip], rates[hip] = -0.3 * math.sin(phase) ** 2, -0.3 * math.pi * math.sin(2 * phase)
        h.command(data, targets, rates)
        mujoco.mj_step(model, data)
        worst_coupling = max(worst_coupling, abs(data.qpos[h.coupled_qpos_adr] - h.joint_positions(data)[hip]))
    assert h.joint_positions(data)[head] == pytest.approx(0.4, abs=0.01)
    assert handles["red"].joint_positions(data)[head] == pytest.approx(0.0, abs=0.01)
    assert worst_coupling < 0.002


def test_handles_match_a_name_lookup(scene):
    model, data, handles = scene
    h = handles["red"]
    assert isinstance(h, RobotHandles)
    for i, name in enumerate(JOINT_NAMES):
        assert h.qpos_adr[i] == model.joint(f"red/{name}").qposadr[0]
    assert h.root_pose(data)[:2] == pytest.approx([0.0, 0.0])
    assert [model.site(s).name for s in h.sole_sites] == [f"red/{f}_sole" for f in FOOT_NAMES]


@pytest.mark.parametrize("make, field", [
    (lambda: RobotPlacement("", 0, 0), "RobotPlacement.name"),
    (lambda: RobotPlacement("a/b", 0, 0), "RobotPlacement.name"),
    (lambda: RobotPlacement("red", float("nan"), 0), "RobotPlacement.x"),
    (lambda: RobotPlacement("red", 0, float("inf")), "RobotPlacement.y"),
    (lambda: RobotPlacement("red", 0, 0, "north"), "RobotPlacement.yaw"),
    (lambda: Obstacle("cone", 0, 0, radius=0.1), "Obstacle.kind"),
    (lambda: Obstacle("cylinder", 0, 0), "Obstacle.radius"),
    (lambda: Obstacle("cylinder", 0, 0, radius=-0.1), "Obstacle.radius"),
    (lambda: Obstacle("cylinder", 0, 0, radius=0.1, half_x=0.2), "Obstacle.half_x"),
    (lambda: Obstacle("box", 0, 0, half_x=0.1, half_y=0.0), "Obstacle.half_y"),
    (lambda: Obstacle("box", 0, 0, half_x=0.1, half_y=0.1, height=0), "Obstacle.height"),
    (lambda: Obstacle("box", float("nan"), 0, half_x=0.1, half_y=0.1), "Obstacle.x"),
    (lambda: build_scene([]), "robots"),
    (lambda: build_scene([RobotPlacement("red", 0, 0), RobotPlacement("red", 1, 0)]), "robots[1].name"),
    (lambda: build_scene([("red", 0, 0)]), "robots[0]"),
    (lambda: build_scene(ROBOTS, [0.3]), "obstacles[0]"),
    (lambda: build_scene(ROBOTS, floor_size=-1.0), "floor_size"),
])
def test_invalid_input_names_the_field(make, field):
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        make()


POINTS = nao.FSR_POSITIONS["left"]


def test_fsr_distribution_reproduces_force_and_cop():
    rng = np.random.default_rng(3)
    points = np.asarray(POINTS)
    for _ in range(50):
        weights = rng.dirichlet(np.ones(4))
        cop = weights @ points  # anywhere inside the FSR quadrilateral
        force = rng.uniform(1, 60)
        f = fsr_distribution(force, cop, POINTS)
        assert f.min() >= 0 and f.sum() == pytest.approx(force)
        np.testing.assert_allclose(f @ points / force, cop, atol=1e-12)


def test_fsr_distribution_is_minimum_norm_when_unconstrained():
    points = np.asarray(POINTS)
    a = np.vstack([np.ones(4), points.T])
    cop = points.mean(axis=0)
    f = fsr_distribution(20.0, cop, POINTS)
    np.testing.assert_allclose(f, np.linalg.pinv(a) @ (20.0 * np.array([1.0, *cop])), atol=1e-12)


def test_fsr_distribution_outside_the_sensors_uses_the_nearest_edge():
    f = fsr_distribution(30.0, np.array([0.095, 0.0]), POINTS)  # ahead of the front sensors
    assert f.sum() == pytest.approx(30.0) and f.min() >= 0
    assert f[2] == pytest.approx(0, abs=1e-9) and f[3] == pytest.approx(0, abs=1e-9)
    assert fsr_distribution(0.0, np.zeros(2), POINTS).tolist() == [0, 0, 0, 0]
    assert fsr_distribution(-5.0, np.zeros(2), POINTS).tolist() == [0, 0, 0, 0]
