import math

import numpy as np
import pytest

from robot_agent.footsteps import FootstepOrientationQP, ObstacleSighting, avoidance_direction, obstacle_weight
from robot_agent.params import FootstepParams

P = FootstepParams()


def test_pursuer_weighs_obstacles_ahead_and_evader_those_behind():
    assert obstacle_weight(0.0, "pursuer", P) == 1.0
    assert obstacle_weight(math.pi, "pursuer", P) == 0.0
    assert obstacle_weight(math.pi, "evader", P) == 1.0
    assert obstacle_weight(0.0, "evader", P) == 0.0
    assert obstacle_weight(-math.pi / 2 - 0.01, "pursuer", P) == 0.0


def test_weight_is_smooth_and_monotone_across_the_taper():
    angles = np.linspace(0.0, math.pi, 400)
    w = np.array([obstacle_weight(a, "pursuer", P) for a in angles])
    assert np.all(np.diff(w) <= 1e-12)
    assert np.max(np.abs(np.diff(w))) < 0.02  # no jump anywhere


def test_avoidance_direction_turns_away_from_the_obstacle():
    assert avoidance_direction(0.3) == pytest.approx(0.3 - math.pi / 2)  # obstacle left: turn right
    assert avoidance_direction(-0.3) == pytest.approx(-0.3 + math.pi / 2)


def test_without_obstacle_orientations_follow_omega():
    qp = FootstepOrientationQP(2, 0.3, P)
    thetas = qp.solve(theta0=0.2, omega=0.15, heading=0.2, role="pursuer", obstacle=None)
    assert thetas == pytest.approx([0.2 + 0.045, 0.2 + 0.09], abs=1e-6)


def test_turn_rate_is_bounded_by_theta_max():
    qp = FootstepOrientationQP(3, 0.3, P)
    thetas = qp.solve(0.0, 5.0, 0.0, "pursuer", None)
    steps = np.diff(np.concatenate([[0.0], thetas]))
    assert np.all(np.abs(steps) <= P.theta_max + 1e-12)
    assert steps == pytest.approx([P.theta_max] * 3)


def test_near_obstacle_ahead_turns_towards_theta_avo():
    qp = FootstepOrientationQP(2, 0.3, P)
    near = qp.solve(0.0, 0.0, 0.0, "pursuer", ObstacleSighting(distance=0.1, bearing=0.2))
    far = qp.solve(0.0, 0.0, 0.0, "pursuer", ObstacleSighting(distance=2.0, bearing=0.2))
    behind = qp.solve(0.0, 0.0, 0.0, "pursuer", ObstacleSighting(distance=0.1, bearing=math.pi - 0.2))
    assert near[-1] < -0.3  # towards 0.2 − π/2, at most θmax per step
    assert abs(far[-1]) < 0.05 * abs(near[-1])  # the 1/d² modulation
    assert behind == pytest.approx([0.0, 0.0], abs=1e-9)  # ignored by the pursuer


def test_evader_ignores_obstacles_in_front():
    qp = FootstepOrientationQP(2, 0.3, P)
    assert qp.solve(0.0, 0.0, 0.0, "evader", ObstacleSighting(0.1, 0.2)) == pytest.approx([0.0, 0.0], abs=1e-9)
    assert abs(qp.solve(0.0, 0.0, 0.0, "evader", ObstacleSighting(0.1, math.pi - 0.2))[-1]) > 0.3
