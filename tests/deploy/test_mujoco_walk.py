"""One NAO walking in MuJoCo with the walking controller in-process (`deploy.mujoco_walker`):
standing, straight, backwards, a circle, turning on the spot, starting and stopping, and
walking at a wall. Real physics, no mocks; the controller reads only proprioception.

Acceptance, every walk: no fall, the measured CoP inside the support sole (2 mm from its
edges) in at least 99 % of single support, the feet never touch each other, the swing
foot does not touch the floor while it is in the air. Standing lasts 30 s and the straight
walk 60 s; the circle is one full turn at ω = 0.2 rad/s.

Each walk is walked by three bodies: the world's (10 ms, commands applied at once), and a
body one tick late as a NAO's LoLA is, at 10 ms and at LoLA's 12 ms; the controller is told
the delay (`walking.actuation_delay`) and its gait timing follows the period."""

from __future__ import annotations

import argparse
import math

import pytest

from deploy.commands.world import resolve_scenario
from deploy.mujoco_walker import MujocoWalker, Segment, single_robot_scenario
from robot_agent.params import ControllerParams

COP_INSIDE = 0.99
SCUFF = 0.02
# (control period s, actuation delay ticks)
BODIES = {"world": (0.01, 0), "late-10ms": (0.01, 1), "lola-12ms": (0.012, 1)}


@pytest.fixture(params=sorted(BODIES))
def body(request):
    return BODIES[request.param]


def walk(segments, duration, scenario=None, body=BODIES["world"]):
    period, delay = body
    if scenario is None:
        scenario = single_robot_scenario(control_period_s=period)
    walker = MujocoWalker(scenario, params=ControllerParams.from_mapping(dict(scenario.controller))
                          .with_actuation_delay(delay), actuation_delay=delay)
    walker.start_soles = {foot: walker._true_sole(foot) for foot in ("left", "right")}
    walker.run(tuple(segments), duration)
    return walker, walker.summary()


def check_gait(summary):
    assert not summary["fell"], summary["fall_reason"]
    assert summary["cop_inside_fraction"] >= COP_INSIDE
    assert not summary["feet_touched"]
    assert summary["swing_scuff_fraction"] <= SCUFF
    assert summary["qp_fallbacks"] <= 20  # the first steps from standing may need a few


def test_stands_still_for_30_s(body):
    walker, summary = walk([Segment(0.0, 0.0, 0.0)], 30.0, body=body)
    assert not summary["fell"] and not summary["feet_touched"]
    assert summary["footsteps"] == 0
    for foot, start in walker.start_soles.items():
        assert abs(walker._true_sole(foot) - start).max() < 0.002
    # The CoM goes from where the stand pose puts it (1 cm ahead of the ankles) to where the
    # MPC keeps it, midway between the footsteps (the soles' centres), and stays there.
    assert summary["distance_m"] < 0.03
    assert summary["max_tilt_rad"] < 0.05
    assert summary["odometry_drift_m"] < 0.005  # nothing moves, so nothing drifts


@pytest.fixture(scope="module", params=sorted(BODIES))
def straight(request):
    return walk([Segment(0.0, 0.0, 0.0), Segment(1.0, 0.1, 0.0)], 61.0, body=BODIES[request.param])


def test_walks_straight_at_0_1_m_s_for_60_s(straight):
    walker, summary = straight
    check_gait(summary)
    assert summary["footsteps"] >= 190  # 0.3 s steps (0.288 s at 12 ms)
    # The IS-MPC tracks v only as a cost, under a kinematic box: about 0.09 m/s here.
    assert 0.08 * 60 <= summary["distance_m"] <= 0.11 * 60
    assert abs(summary["final_pose"]["turned_rad"]) < 0.15
    assert abs(summary["final_pose"]["y"]) < 0.3


def test_swing_feet_do_not_scuff_and_stance_feet_hardly_slip(straight):
    _, summary = straight
    assert summary["swing_scuff_fraction"] <= SCUFF
    assert summary["foot_slip_max_step_m"] < 0.005
    assert summary["landing_error_mean_m"] < 0.01


def test_odometry_drift_is_reported_and_small(straight):
    _, summary = straight
    # The estimator's frame is carried from sole to sole: it loses only what slips.
    assert summary["odometry_drift_m"] < 0.05 * summary["distance_m"]
    assert summary["fsr_zmp_error_m"]["p50"] < 0.02


def test_walks_backwards(body):
    _, summary = walk([Segment(0.0, 0.0, 0.0), Segment(1.0, -0.1, 0.0)], 12.0, body=body)
    check_gait(summary)
    assert summary["final_pose"]["x"] < -0.8


def test_walks_a_circle_at_omega_0_2(body):
    # Two thirds of a turn (20 s) to keep the test short: the heading follows ω, and the CoM
    # stays on a circle of radius about v/ω = 0.5 m (the chord of 240° is √3 r).
    walker, summary = walk([Segment(0.0, 0.0, 0.0), Segment(1.0, 0.1, 0.2)], 21.0, body=body)
    check_gait(summary)
    turned = summary["final_pose"]["turned_rad"] % (2 * math.pi)
    assert 3.2 < turned < 4.6
    assert summary["path_m"] > 1.2
    assert 0.6 < summary["distance_m"] < 1.0


def test_turns_on_the_spot(body):
    _, summary = walk([Segment(0.0, 0.0, 0.0), Segment(1.0, 0.0, 0.3)], 11.0, body=body)
    check_gait(summary)
    assert 1.5 < summary["final_pose"]["turned_rad"] % (2 * math.pi) < 3.5  # ω·t = 3 rad asked
    assert summary["distance_m"] < 0.15


def test_starts_and_stops(body):
    segments = [Segment(0.0, 0.0, 0.0), Segment(1.0, 0.1, 0.0), Segment(5.0, 0.0, 0.0),
                Segment(8.0, 0.1, 0.1), Segment(12.0, 0.0, 0.0)]
    walker, summary = walk(segments, 16.0, body=body)
    check_gait(summary)
    assert walker.controller.gait.timeline.state == "standing"
    assert summary["footsteps"] >= 20
    # Standing again at the end: both feet carry the robot, the CoM is at rest.
    state = walker.last.estimate
    assert state.contact == {"left": True, "right": True}
    assert abs(state.com_velocity[:2]).max() < 0.02


def test_a_wall_deflects_the_walk_without_being_touched():
    scenario = resolve_scenario("wall-walk")
    walker, summary = walk([Segment(0.0, 0.0, 0.0), Segment(1.0, 0.1, 0.0)], 20.0, scenario)
    check_gait(summary)
    assert summary["obstacle_sightings"] > 0
    assert not summary["obstacle_contact"]
    assert summary["min_clearance_m"] > 0.0
    # Walking straight would have met the wall about 0.95 m ahead; it turned along it instead.
    assert abs(summary["final_pose"]["turned_rad"]) > 0.3
    assert summary["path_m"] > 1.2


def test_the_walk_takes_its_settings_from_the_scene_the_file_and_the_command_line(tmp_path):
    """`pursuit walk`: the scene's [controller], then --params, then --dcm-gain, each over
    the last, all into the one parameter set the controller is built from."""
    from deploy.commands.walk import build_walker
    from deploy.errors import UsageError
    from deploy.toml_writer import toml_text

    params = tmp_path / "walk.toml"
    params.write_text(toml_text({"walking": {"gyro_feedback": [0.02, 0.01], "correction": {"gain": 0.2},
                                             "estimator": {"tilt_time_constant": 0.3}}}))
    args = argparse.Namespace(duration=1.0, mass_scale=1.0, mass_noise=0.0, scene="wall-walk", params=str(params),
                              dcm_gain=None, torso_com=(0.0, 0.0, 0.0), seed=0, push=[])
    settings = build_walker(args).controller.settings
    assert settings.gyro_feedback == (0.02, 0.01) and settings.correction.gain == 0.2
    assert settings.estimator.tilt_time_constant == 0.3 and settings.estimator.detect_support is False
    args.dcm_gain = 0.0
    walker = build_walker(args)
    assert walker.controller.settings.correction.gain == 0.0 and walker.controller.settings.gyro_feedback == (0.02, 0.01)
    assert walker.controller.estimator.settings.tilt_time_constant == 0.3
    args.dcm_gain = 2.0
    with pytest.raises(UsageError, match=r"^--dcm-gain: walking.correction.gain: must be in \[0, 1\]$"):
        build_walker(args)
    args.dcm_gain, args.params = None, str(tmp_path / "absent.toml")
    with pytest.raises(UsageError, match="absent.toml: cannot read"):
        build_walker(args)
