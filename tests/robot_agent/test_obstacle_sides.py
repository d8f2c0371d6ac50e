"""Which way round an obstacle: the evader's side of (2) and the tangent of (3), the
paper's rules beside the default ones, with signs worked out here from the geometry."""

from __future__ import annotations

import math

import pytest

from robot_agent.footsteps import FootstepOrientationQP, ObstacleSighting, goal_side, paper_side, tangent
from robot_agent.params import FootstepParams, VelocityParams
from robot_agent.velocity import LineOfSight, VelocityLaw

AHEAD = LineOfSight(bearing=0.0, range=0.9)  # the pursuer dead ahead, inside the safety area


def evader(**settings) -> VelocityLaw:
    return VelocityLaw("evader", VelocityParams(**settings))


def test_the_evaders_side_changes_when_its_way_is_blocked():
    # Pursuer dead ahead: the paper's side is θeva = π/2 and, walking backwards, the evader
    # moves towards π/2 + π = −π/2, to its right. An obstacle 0.4 m away at −100° lies on
    # that way: the evader takes the other side and moves to its left instead.
    law = evader()
    cmd = law.update(AHEAD, ObstacleSighting(distance=0.4, bearing=math.radians(-100)))
    assert cmd.heading_error == pytest.approx(-math.pi / 2)
    assert cmd.v < 0 and cmd.omega < 0  # turns right, so that its back points left
    assert law.side == -1.0


@pytest.mark.parametrize("sighting", [
    ObstacleSighting(distance=0.4, bearing=math.radians(100)),  # on the other side: not in the way
    ObstacleSighting(distance=0.4, bearing=math.radians(-10)),  # ahead, beside the pursuer
    ObstacleSighting(distance=1.5, bearing=math.radians(-90)),  # in the way but far
    None,
])
def test_the_evader_keeps_the_papers_side_when_nothing_is_in_its_way(sighting):
    cmd = evader().update(AHEAD, sighting)
    assert cmd.heading_error == pytest.approx(math.pi / 2)


def test_an_obstacle_exactly_at_the_evasion_range_counts():
    """The range is inclusive: an obstacle in the way at exactly `evasion_obstacle_range`
    changes the side, one a millimetre beyond does not."""
    at = VelocityParams().evasion_obstacle_range
    law = evader()
    law.update(AHEAD, ObstacleSighting(distance=at, bearing=-math.pi / 2))
    assert law.side == -1.0
    law = evader()
    law.update(AHEAD, ObstacleSighting(distance=at + 1e-3, bearing=-math.pi / 2))
    assert law.side == 1.0


def test_the_papers_evader_never_changes_side():
    cmd = evader(evasion_side="paper").update(AHEAD, ObstacleSighting(distance=0.3, bearing=-math.pi / 2))
    assert cmd.heading_error == pytest.approx(math.pi / 2)


def test_the_evaders_side_does_not_dither():
    law = evader()
    law.update(AHEAD, ObstacleSighting(distance=0.4, bearing=-math.pi / 2))
    assert law.side == -1.0
    # Now it moves to its left, away from the obstacle on its right: the obstacle drifting
    # by 50° (behind it now) does not bring it back to the first side ...
    for degrees in (-90, -110, -130, -140):
        law.update(AHEAD, ObstacleSighting(distance=0.4, bearing=math.radians(degrees)))
        assert law.side == -1.0
    # ... an obstacle on its new way does.
    law.update(AHEAD, ObstacleSighting(distance=0.4, bearing=math.radians(80)))
    assert law.side == 1.0


def test_tangents_and_the_papers_side_by_the_sign_of_the_bearing():
    assert paper_side(0.3) == 1.0 and paper_side(-0.3) == -1.0
    assert tangent(0.3, 1.0) == pytest.approx(0.3 - math.pi / 2)  # obstacle left: turn right
    assert tangent(-0.3, -1.0) == pytest.approx(-0.3 + math.pi / 2)
    assert tangent(math.pi - 0.1, 1.0) == pytest.approx(math.pi / 2 - 0.1)


def test_the_goal_side_is_the_tangent_nearer_the_wanted_direction_and_holds():
    # Obstacle dead ahead (slightly left), the wanted direction 0.4 rad to the left: the
    # paper's rule turns right (θobs > 0), the goal's turns left.
    assert paper_side(0.05) == 1.0
    side = goal_side(0.05, desired=0.4, current=None, margin=0.3)
    assert tangent(0.05, side) == pytest.approx(0.05 + math.pi / 2)
    # Wanted direction now straight ahead: within the margin, the side holds ...
    assert goal_side(0.05, desired=0.0, current=side, margin=0.3) == side
    # ... well to the right, it changes.
    assert goal_side(0.05, desired=-0.6, current=side, margin=0.3) == -side


def test_the_footstep_qp_goes_round_on_the_wanted_side():
    def first_turn(avoidance_side: str, desired: float) -> float:
        qp = FootstepOrientationQP(2, 0.3, FootstepParams(avoidance_side=avoidance_side, k_obs=0.5))
        thetas = qp.solve(theta0=0.0, omega=0.0, heading=0.0, role="pursuer",
                          obstacle=ObstacleSighting(distance=0.3, bearing=0.05), desired=desired)
        return float(thetas[-1])

    assert first_turn("paper", desired=0.4) < -0.1  # away from the obstacle's side: right
    assert first_turn("goal", desired=0.4) > 0.1  # towards the evader: left
    assert first_turn("goal", desired=-0.4) < -0.1


def test_the_footstep_qp_holds_its_side_while_it_sees_the_obstacle_and_chooses_afresh_after():
    """The QP remembers the side it took (the hysteresis of `goal_side`) only while it
    sees the obstacle."""
    qp = FootstepOrientationQP(2, 0.3, FootstepParams(k_obs=0.5))
    seen = ObstacleSighting(distance=0.3, bearing=0.05)
    qp.solve(theta0=0.0, omega=0.0, heading=0.0, role="pursuer", obstacle=seen, desired=0.4)
    assert tangent(0.05, qp.side) == pytest.approx(0.05 + math.pi / 2)  # left, towards 0.4
    # Straight ahead is now wanted: the right tangent is nearer, by less than the margin.
    left, right = abs(0.05 + math.pi / 2), abs(0.05 - math.pi / 2)
    assert 0.0 < left - right < FootstepParams().avoidance_side_margin
    qp.solve(theta0=0.0, omega=0.0, heading=0.0, role="pursuer", obstacle=seen, desired=0.0)
    assert tangent(0.05, qp.side) == pytest.approx(0.05 + math.pi / 2)  # held
    # Out of sight, then seen again with the same wish: chosen afresh, the nearer tangent.
    qp.solve(theta0=0.0, omega=0.0, heading=0.0, role="pursuer", obstacle=None, desired=0.0)
    assert qp.side is None
    qp.solve(theta0=0.0, omega=0.0, heading=0.0, role="pursuer", obstacle=seen, desired=0.0)
    assert tangent(0.05, qp.side) == pytest.approx(0.05 - math.pi / 2)


def test_the_evader_keeps_its_side_when_the_other_is_blocked_as_much():
    """With the pursuer 0.45 m dead ahead (nearer than flee_full_distance) each side's way is
    30° from straight back (bearing ±π): the first side's at −150° (θdes = 30°), the
    other's at +150° (θdes = −30°). An obstacle 0.4 m straight behind is 30° off both:
    blocked either way, so no switch (and no flipping from side to side each evaluation).
    One at −140° blocks only the first (10° off it, 70° off the other; blocked is within
    60°): a switch; one at +140° blocks only the other: none."""
    near = LineOfSight(bearing=0.0, range=0.45)
    law = evader(safety_radius=10.0)
    for _ in range(3):
        assert law.update(near, ObstacleSighting(distance=0.4, bearing=math.pi)).heading_error == \
            pytest.approx(math.pi / 6)
        assert law.side == 1.0
    kept = evader(safety_radius=10.0)
    assert kept.update(near, ObstacleSighting(0.4, math.radians(140))).heading_error == pytest.approx(math.pi / 6)
    assert kept.side == 1.0
    switched = evader(safety_radius=10.0)
    cmd = switched.update(near, ObstacleSighting(0.4, math.radians(-140)))
    assert switched.side == -1.0 and cmd.heading_error == pytest.approx(-math.pi / 6)
