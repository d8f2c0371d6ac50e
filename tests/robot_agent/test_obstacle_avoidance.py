"""Obstacle handling pinned on the LIP walker (deploy.lip_walker): every footstep of every
obstacle walk keeps its distance ≥ λ from the obstacle, measured here from the geometry
(the cylinder's centre and radius), not from the code under test; every plan meets the
half-plane (9) of its tick; and the half-plane is the one the paper draws.

The walks are chosen so that (9) is what holds the feet back: with kobs = 0 the footstep
orientations (3) do not turn away at all, and the turning walk brushes past its cylinder.
Each walk also checks that the constraint was reached (a footstep within 2 cm of λ), so
that it cannot pass by never coming near.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from deploy.lip_walker import Cylinder, LipWalker
from robot_agent.params import ControllerParams
from robot_agent.velocity import VelocityCommand

LAMBDA = ControllerParams().mpc.obstacle_safety
TOL = 2e-3  # m: OSQP's tolerance is 1e-3

WALKS = {
    # name: (parameter overrides, role, cylinder (x, y, r), v, ω, seconds, (9) reached)
    "pursuer straight at it, no turning away": ({"footsteps": {"k_obs": 0.0}}, "pursuer", (0.8, 0.05, 0.15),
                                                0.1, 0.0, 12.0, True),
    "evader backing into it, no turning away": ({"footsteps": {"k_obs": 0.0}}, "evader", (-0.8, -0.05, 0.15),
                                                -0.1, 0.0, 12.0, True),
    "pursuer turning past it": ({}, "pursuer", (0.9, 0.55, 0.2), 0.1, 0.15, 20.0, True),
    "pursuer straight at it, turning away": ({}, "pursuer", (1.0, 0.05, 0.15), 0.1, 0.0, 25.0, False),
}


def surface_distance(point, cylinder: tuple[float, float, float]) -> float:
    x, y, r = cylinder
    return math.hypot(point[0] - x, point[1] - y) - r


@pytest.fixture(scope="module", params=list(WALKS), ids=list(WALKS))
def obstacle_walk(request):
    overrides, role, cylinder, v, omega, seconds, reached = WALKS[request.param]
    walker = LipWalker(ControllerParams.from_mapping(overrides), role, (Cylinder(*cylinder),))
    outputs = [walker.tick(VelocityCommand(v, omega, 0.0, False)) for _ in range(int(round(seconds / 0.01)))]
    return walker, outputs, cylinder, reached


def test_every_footstep_keeps_lambda_from_the_obstacle(obstacle_walk):
    walker, _, cylinder, reached = obstacle_walk
    landed = walker.log.footsteps
    assert len(landed) >= 30
    clearances = [surface_distance((f.x, f.y), cylinder) for f in landed]
    assert min(clearances) >= LAMBDA - TOL, min(clearances)
    if reached:
        assert min(clearances) < LAMBDA + 0.02, min(clearances)


def test_every_plan_meets_its_ticks_half_plane(obstacle_walk):
    """(9) for every footstep the MPC placed, on every tick the hard problem was solved."""
    _, outputs, _, _ = obstacle_walk
    worst, checked = math.inf, 0
    for out in outputs:
        if out.obstacle is None or out.solution.fallback:
            continue
        margins = (out.solution.footsteps[:, :2] - out.obstacle.point) @ out.obstacle.normal
        worst = min(worst, float(margins.min()))
        checked += 1
    assert checked > 0.9 * len(outputs)
    assert worst >= -TOL, worst


def test_the_half_plane_lies_lambda_from_the_closest_obstacle_point_facing_the_com(obstacle_walk):
    """B is the closest obstacle point moved λ towards the CoM, and the normal points from
    the obstacle to the CoM: the line the paper draws through B, normal to the direction of
    the closest point."""
    walker, outputs, cylinder, _ = obstacle_walk
    x, y, r = cylinder
    coms = [np.zeros(2)] + walker.log.com[:-1]  # the CoM each tick planned from
    for com, out in zip(coms, outputs):
        away = (com - [x, y]) / np.linalg.norm(com - [x, y])
        closest = np.array([x, y]) + r * away
        np.testing.assert_allclose(out.obstacle.normal, away, atol=1e-9)
        np.testing.assert_allclose(out.obstacle.point, closest + LAMBDA * away, atol=1e-9)


def test_without_turning_away_the_constraint_alone_stops_the_walk_short_of_the_obstacle():
    """kobs = 0: nothing steers; (9) holds the feet, so the pursuer halts λ short of the
    cylinder instead of walking into it, and has not passed it after 12 s."""
    walker = LipWalker(ControllerParams.from_mapping({"footsteps": {"k_obs": 0.0}}), "pursuer",
                       (Cylinder(0.8, 0.05, 0.15),))
    walker.walk(0.1, 0.0, 12.0)
    com = np.array(walker.log.com)
    assert com[:, 0].max() < 0.8 - 0.15 - LAMBDA + 0.05
    assert abs(walker.log.heading[-1]) < 1e-9  # it did not turn
