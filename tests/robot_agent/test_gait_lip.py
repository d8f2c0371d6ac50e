"""The gait core closed-loop on the LIP model (deploy.lip_walker): balance, stability,
footstep feasibility, obstacle avoidance and velocity tracking."""

import math

import numpy as np
import pytest

from deploy.lip_walker import Cylinder, LipWalker, summarize
from robot_agent.params import ControllerParams
from robot_agent.velocity import VelocityCommand

TOL = 2e-3  # OSQP's tolerance is 1e-3 (m); constraints hold to about that


@pytest.fixture(scope="module")
def turning_walk():
    walker = LipWalker(ControllerParams())
    walker.walk(0.1, 0.15, 60.0)
    return walker


@pytest.fixture(scope="module")
def straight_walk():
    walker = LipWalker(ControllerParams())
    walker.walk(0.1, 0.0, 20.0)
    return walker


def test_com_stays_bounded_for_60_s_with_the_stability_constraint(turning_walk):
    summary = summarize(turning_walk, 0.1, 0.15)
    assert summary["com_bounded"]
    assert summary["footsteps"] >= 195
    # Rare ticks exhaust the iteration limit twice and reuse the shifted plan (fallback 2).
    assert summary["qp_failures"] <= 0.005 * 6000


def test_zmp_stays_in_the_support_region_every_tick(turning_walk, straight_walk):
    for walker in (turning_walk, straight_walk):
        log = walker.log
        assert any(log.single_support) and not all(log.single_support)
        assert max(log.zmp_violation) == 0.0


def test_footsteps_respect_kinematic_feasibility_and_theta_max(turning_walk):
    p = turning_walk.params.mpc
    steps = turning_walk.log.footsteps
    assert len(steps) > 100
    for prev, nxt in zip(steps, steps[1:]):
        c, s = math.cos(prev.theta), math.sin(prev.theta)
        dx, dy = nxt.x - prev.x, nxt.y - prev.y
        local = np.array([c * dx + s * dy, -s * dx + c * dy])
        side = 1.0 if nxt.side == "left" else -1.0
        assert nxt.side != prev.side
        assert abs(local[0]) <= p.footstep_box_x + TOL
        assert abs(local[1] - side * p.step_width) <= p.footstep_box_y + TOL
        assert abs(nxt.theta - prev.theta) <= p.n_footsteps * 0 + turning_walk.params.footsteps.theta_max + 1e-9


def steady_velocity(walker, settle=3.0):
    log = walker.log
    k = int(settle / walker.params.mpc.delta)
    v = np.array(log.com_velocity[k:])
    heading = np.array(log.heading[k:])
    along = v[:, 0] * np.cos(heading) + v[:, 1] * np.sin(heading)
    return float(np.mean(along))


def test_velocity_tracks_the_reference_within_10_percent(turning_walk, straight_walk):
    assert steady_velocity(straight_walk) == pytest.approx(0.1, rel=0.10)
    assert steady_velocity(turning_walk) == pytest.approx(0.1, rel=0.10)
    # Turning at ω: the heading advances at ω, so the CoM moves along v(cos θ, sin θ).
    log = turning_walk.log
    turn_rate = (log.heading[-1] - log.heading[1000]) / ((len(log.heading) - 1001) * 0.01)
    assert turn_rate == pytest.approx(0.15, rel=0.10)


def test_literal_footstep_box_caps_the_speed():
    """(8) read literally (±x_f^max/2 per step) allows 0.025 m per 0.3 s step."""
    params = ControllerParams.from_mapping({"mpc": {"footstep_box_halved": True}})
    walker = LipWalker(params)
    walker.walk(0.1, 0.0, 10.0)
    assert steady_velocity(walker) < 0.025 / 0.3 + 1e-3


@pytest.fixture(scope="module")
def obstacle_walk():
    obstacle = Cylinder(1.0, 0.05, 0.15)
    walker = LipWalker(ControllerParams(), obstacles=(obstacle,))
    walker.walk(0.1, 0.0, 25.0)
    return walker, obstacle


def test_walking_at_an_obstacle_turns_away_and_passes_it(obstacle_walk):
    walker, obstacle = obstacle_walk
    com = np.array(walker.log.com)
    assert com[-1, 0] > obstacle.x + 0.5  # passed it
    assert min(obstacle.closest_point(c)[1] for c in com) > 0.1  # never near the surface
    # Deflected to the right (obstacle centre is slightly left of the path), i.e. towards θavo.
    assert com[:, 1].min() < -(obstacle.radius - 0.05)
    assert summarize(walker, 0.1, 0.0)["max_zmp_violation_m"] == 0.0


@pytest.mark.parametrize("role, v, obstacle", [("pursuer", 0.1, Cylinder(-0.5, 0.0, 0.2)), ("evader", -0.1, Cylinder(0.5, 0.0, 0.2))])
def test_obstacles_outside_the_half_plane_of_motion_do_not_steer(role, v, obstacle):
    with_obstacle = LipWalker(ControllerParams(), role, (obstacle,))
    free = LipWalker(ControllerParams(), role)
    for walker in (with_obstacle, free):
        walker.walk(v, 0.0, 6.0)
    assert with_obstacle.log.heading[-1] == pytest.approx(free.log.heading[-1], abs=1e-9)
    # The inactive half-plane rows of (9) still shift OSQP's iterates within its 1e-3
    # tolerance; over 6 s of walking that moves the CoM by millimetres, not a steer.
    assert np.allclose(with_obstacle.log.com[-1], free.log.com[-1], atol=1e-2)


def test_evader_walks_backwards_and_steers_around_an_obstacle_behind_it():
    obstacle = Cylinder(-1.0, -0.05, 0.15)
    walker = LipWalker(ControllerParams(), "evader", (obstacle,))
    walker.walk(-0.1, 0.0, 25.0)
    com = np.array(walker.log.com)
    assert com[-1, 0] < obstacle.x - 0.5
    assert min(obstacle.closest_point(c)[1] for c in com) > 0.1


def test_start_and_stop():
    walker = LipWalker(ControllerParams())
    walker.walk(0.0, 0.0, 1.0)
    assert walker.log.footsteps == [] and np.allclose(walker.log.com[-1], 0.0, atol=1e-4)
    walker.walk(0.1, 0.0, 4.0)
    moved = len(walker.log.footsteps)
    assert moved >= 10
    walker.walk(0.0, 0.0, 4.0)
    assert len(walker.log.footsteps) <= moved + 2
    assert walker.gait.timeline.state == "standing"
    assert np.linalg.norm(walker.log.com_velocity[-1]) < 0.01
    assert max(walker.log.zmp_violation) == 0.0


def test_turning_on_the_spot():
    walker = LipWalker(ControllerParams())
    walker.walk(0.0, 0.2, 10.0)
    com = np.array(walker.log.com)
    assert np.linalg.norm(com[-1]) < 0.1
    assert walker.log.heading[-1] > 1.0
    assert max(walker.log.zmp_violation) == 0.0


def walk_until_divergence(tail, horizon, seconds):
    # Unblocked ZMP (the paper's exact problem): four 50 ms blocks are too coarse a plan
    # for a 0.2 s horizon to stay feasible through the double supports.
    mpc = {"tail": tail, "horizon": horizon, "zmp_block": 0.01}
    walker = LipWalker(ControllerParams.from_mapping({"mpc": mpc}))
    command = VelocityCommand(0.1, 0.15, 0.0, False)
    for _ in range(int(seconds / 0.01)):
        walker.tick(command)
        if not np.all(np.isfinite(walker.state.com)) or np.linalg.norm(walker.state.com) > 20.0:
            break
    return walker


def test_the_stability_constraint_is_what_keeps_a_short_horizon_bounded():
    """IS-MPC's claim: (7) bounds the CoM whatever the horizon. At Th = 0.2 s the same
    MPC without (7) runs away within seconds; with it the CoM stays over the feet. (At
    Th = 0.6 s the velocity term of (5) alone happens to stabilise this LIP walk: a 60 s
    run without (7) stayed bounded, so the contrast is shown where the horizon is short.)"""
    without = walk_until_divergence("none", 0.2, 10.0)
    assert not summarize(without, 0.1, 0.15)["com_bounded"]
    with_constraint = walk_until_divergence("truncated", 0.2, 10.0)
    summary = summarize(with_constraint, 0.1, 0.15)
    assert summary["com_bounded"] and summary["max_zmp_violation_m"] == 0.0


@pytest.mark.parametrize("tail", ["truncated", "periodic", "anticipative"])
def test_every_stability_tail_walks(tail):
    walker = LipWalker(ControllerParams.from_mapping({"mpc": {"tail": tail}}))
    walker.walk(0.1, 0.15, 12.0)
    summary = summarize(walker, 0.1, 0.15)
    assert summary["com_bounded"] and summary["max_zmp_violation_m"] == 0.0
    assert summary["qp_failures"] == 0
    assert steady_velocity(walker) == pytest.approx(0.1, rel=0.15)
