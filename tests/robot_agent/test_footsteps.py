import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from messages.angles import wrap_angle
from robot_agent.footsteps import FootstepOrientationQP, ObstacleSighting, avoidance_direction, obstacle_weight, tangent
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


# --- w(θobs) at its edges ---------------------------------------------------------------

FLAT, ZERO = P.weight_flat_half_angle, P.weight_zero_half_angle  # π/6 and π/2
EDGE = 1e-6  # rad, a step across an edge


@pytest.mark.parametrize("role, ahead", [("pursuer", 0.0), ("evader", math.pi)])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_weight_is_one_up_to_the_flat_edge_and_zero_from_the_zero_edge(role, ahead, side):
    """The raised cosine of Fig. 5's shape, on either side of the walking direction (the
    pursuer's front, the evader's back): 1 on the flat edge, just under 1 beyond it,
    ½ halfway down the taper, just over 0 before the zero edge, 0 on it and beyond."""
    at = lambda offset: obstacle_weight(ahead + side * offset, role, P)  # noqa: E731
    assert at(0.0) == 1.0
    assert at(FLAT) == 1.0
    assert 1.0 - 1e-6 < at(FLAT + EDGE) < 1.0
    assert at((FLAT + ZERO) / 2) == pytest.approx(0.5, abs=1e-12)
    # A quarter of the way down: 0.5·(1 + cos(π/4)).
    assert at(FLAT + (ZERO - FLAT) / 4) == pytest.approx(0.5 * (1 + math.sqrt(0.5)), abs=1e-12)
    assert 0.0 < at(ZERO - EDGE) < 1e-6
    assert at(ZERO) == 0.0
    assert at(ZERO + EDGE) == 0.0
    assert at(math.pi) == 0.0  # the other half-plane


def test_weight_edges_follow_the_parameters():
    narrow = FootstepParams(weight_flat_half_angle=0.2, weight_zero_half_angle=0.6)
    assert obstacle_weight(0.2, "pursuer", narrow) == 1.0
    assert obstacle_weight(0.4, "pursuer", narrow) == pytest.approx(0.5, abs=1e-12)
    assert obstacle_weight(-0.6, "pursuer", narrow) == 0.0
    assert obstacle_weight(math.pi - 0.4, "evader", narrow) == pytest.approx(0.5, abs=1e-12)


def test_bearings_are_wrapped_before_weighing():
    """A bearing given a turn off (θ + 2π) is the same direction."""
    for bearing in (0.3, -1.0, 2.0):
        for role in ("pursuer", "evader"):
            assert obstacle_weight(bearing + 2 * math.pi, role, P) == pytest.approx(obstacle_weight(bearing, role, P))
            assert obstacle_weight(bearing - 2 * math.pi, role, P) == pytest.approx(obstacle_weight(bearing, role, P))


# --- θavo, with signs -------------------------------------------------------------------


@pytest.mark.parametrize("bearing, expected", [
    (0.3, 0.3 - math.pi / 2),  # ahead-left: the tangent to the right
    (-0.3, -0.3 + math.pi / 2),  # ahead-right: the tangent to the left
    (math.pi - 0.3, math.pi / 2 - 0.3),  # behind-left: the tangent pointing left (θ grows)
    (-math.pi + 0.3, -math.pi / 2 + 0.3),  # behind-right: the tangent pointing right
    (0.0, -math.pi / 2),  # dead ahead: a fixed choice, to the right, so the plan never dithers
    (2 * math.pi + 0.3, 0.3 - math.pi / 2),  # a turn off: the same direction
])
def test_avoidance_direction_is_the_tangent_away_from_the_obstacle(bearing, expected):
    assert avoidance_direction(bearing) == pytest.approx(expected, abs=1e-12)
    # Orthogonal to the obstacle's direction either way.
    assert math.cos(avoidance_direction(bearing) - bearing) == pytest.approx(0.0, abs=1e-12)


def motion_direction(theta: float, role: str) -> float:
    """The direction a robot with heading θ walks: forwards (pursuer), backwards (evader)."""
    return theta if role == "pursuer" else theta + math.pi


def angle_between(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2 * math.pi))


@pytest.mark.parametrize("role, bearing, turn", [
    ("pursuer", 0.2, -1.0),  # ahead-left: turns right
    ("pursuer", -0.2, 1.0),  # ahead-right: turns left
    ("evader", math.pi - 0.2, 1.0),  # behind-left, walking backwards: turns its heading left
    ("evader", -math.pi + 0.2, -1.0),  # behind-right: turns its heading right
])
def test_a_near_obstacle_turns_each_role_away_to_the_side_it_is_not_on(role, bearing, turn):
    """The sign of the turn, for both roles on both sides, and what it achieves: the
    direction of motion (backwards for the evader) ends further from the obstacle."""
    qp = FootstepOrientationQP(2, 0.3, P)
    thetas = qp.solve(0.0, 0.0, 0.0, role, ObstacleSighting(distance=0.1, bearing=bearing))
    assert turn * thetas[-1] > 0.3
    assert turn * thetas[0] > 0.0 and abs(thetas[-1]) > abs(thetas[0])
    before = angle_between(motion_direction(0.0, role), bearing)
    after = angle_between(motion_direction(thetas[-1], role), bearing)
    assert after > before + 0.3


@pytest.mark.parametrize("role, bearing", [("pursuer", 0.2), ("evader", math.pi - 0.2)])
def test_the_turn_away_is_the_same_in_any_odometry_frame(role, bearing):
    """θavo is relative to the robot's heading: a robot turned by 2 rad in its odometry frame
    (support foot and heading alike) plans the same turn, by 2 rad."""
    qp = FootstepOrientationQP(2, 0.3, P)
    sighting = ObstacleSighting(distance=0.1, bearing=bearing)
    for offset in (2.0, -2.5, 7.0):
        turned = qp.solve(offset, 0.0, offset, role, sighting)
        assert turned - offset == pytest.approx(qp.solve(0.0, 0.0, 0.0, role, sighting), abs=1e-9)


def test_theta_avo_is_placed_within_half_a_turn_of_the_support_foot():
    """The cost never asks for a turn the long way round. Heading 0 and an obstacle
    ahead-left at 0.5708 rad give θavo = −1.0; with the support foot at yaw 3.0 (a wound-up
    odometry frame) that is 4.0 rad down but 2.28 rad up: the orientations turn up."""
    qp = FootstepOrientationQP(2, 0.3, P)
    thetas = qp.solve(3.0, 0.0, 0.0, "pursuer", ObstacleSighting(0.05, math.pi / 2 - 1.0))
    assert 3.0 < thetas[0] < thetas[1] <= 3.0 + 2 * P.theta_max + 1e-12


def test_one_footstep_has_the_closed_form_optimum_with_gain_kobs_w_over_d_squared():
    """With M = 1 and no saturation, (3) is (d/Ts − ω)² + g·(θ0 + d − θavo)² with
    g = kobs·w/d², whose minimiser is d = (ω/Ts + g·(θavo − θ0)) / (1/Ts² + g). Below
    `min_obstacle_distance` the distance is floored."""
    params = FootstepParams(k_obs=2e-4)
    qp = FootstepOrientationQP(1, 0.3, params)
    omega, bearing = 0.1, 0.2  # w = 1 at 0.2 rad
    theta_avo = bearing - math.pi / 2
    for distance, floored in ((0.4, 0.4), (0.2, 0.2), (0.05, 0.05), (0.01, 0.02), (0.001, 0.02)):
        gain = params.k_obs / floored**2
        expected = (omega / 0.3 + gain * theta_avo) / (1 / 0.3**2 + gain)
        step = qp.solve(0.0, omega, 0.0, "pursuer", ObstacleSighting(distance, bearing))[0]
        assert abs(expected) < params.theta_max  # the closed form applies
        assert step == pytest.approx(expected, abs=1e-12), distance


# --- (3) is solved to optimality ----------------------------------------------------------


def cost_gradient(steps: np.ndarray, theta0: float, omega: float, ts: float, gain: float, target: float) -> np.ndarray:
    """∂/∂d of (3) written in the steps d_j = θj − θj−1:
    Σj (d_j/Ts − ω)² + gain·Σj (θ0 + Σ_{i≤j} d_i − θavo)²."""
    heading_errors = theta0 + np.cumsum(steps) - target
    tail_sums = np.cumsum(heading_errors[::-1])[::-1]  # Σ_{j≥k}
    return 2.0 * (steps / ts - omega) / ts + 2.0 * gain * tail_sums


@settings(max_examples=300, deadline=None)
@example(m=2, ts=0.3, theta0=0.0, heading_offset=0.0, omega=0.0, role="evader", sighting=(0.5, -math.pi))  # a tie
# The obstacle term turns left while ω turns right beyond θmax: the second step rests on
# −θmax and the first is free, so the free step must be solved with the bound itself.
@example(m=2, ts=0.5, theta0=0.0, heading_offset=0.0, omega=-1.6, role="evader", sighting=(0.08, 2.1))
@given(
    m=st.integers(1, 4),
    ts=st.sampled_from([0.2, 0.3, 0.5]),
    theta0=st.floats(-10.0, 10.0),
    heading_offset=st.floats(-0.3, 0.3),
    omega=st.floats(-3.0, 3.0),
    role=st.sampled_from(["pursuer", "evader"]),
    sighting=st.none() | st.tuples(st.floats(0.0, 3.0), st.floats(-math.pi, math.pi)),
)
def test_the_orientations_satisfy_the_box_qps_optimality_conditions(m, ts, theta0, heading_offset, omega, role,
                                                                    sighting):
    """KKT of (3) in the steps: every step within ±θmax; where a step is inside, the
    gradient is zero; at +θmax it is ≤ 0, at −θmax ≥ 0. The problem is strictly convex, so
    that is the optimum. The cost is written here from (3), with w and θavo from their
    own tested functions."""
    qp = FootstepOrientationQP(m, ts, P)
    heading = theta0 + heading_offset
    obstacle = None if sighting is None else ObstacleSighting(*sighting)
    thetas = qp.solve(theta0, omega, heading, role, obstacle)
    steps = np.diff(np.concatenate([[theta0], thetas]))
    gain, target = 0.0, theta0
    if obstacle is not None:
        gain = P.k_obs * obstacle_weight(obstacle.bearing, role, P) / max(obstacle.distance, P.min_obstacle_distance) ** 2
        # θavo: the tangent on the side the QP took (which side is for the side rules' own
        # tests; with the obstacle right behind both tie), placed within π of θ0.
        target = theta0 + wrap_angle(heading + tangent(obstacle.bearing, qp.side) - theta0)
    gradient = cost_gradient(steps, theta0, omega, ts, gain, target)
    scale = 1.0 + abs(omega) / ts + gain * m * (abs(target - theta0) + m * P.theta_max)
    tol = 1e-9 * scale
    bound = P.theta_max
    assert np.all(np.abs(steps) <= bound + 1e-12)
    for step, slope in zip(steps, gradient):
        if step >= bound - 1e-12:
            assert slope <= tol, (steps, gradient)
        elif step <= -bound + 1e-12:
            assert slope >= -tol, (steps, gradient)
        else:
            assert abs(slope) <= tol, (steps, gradient)


@pytest.mark.parametrize("m", [0, 7])
def test_the_footstep_count_is_bounded(m):
    with pytest.raises(ValueError, match="^n_footsteps: must be between 1 and 6$"):
        FootstepOrientationQP(m, 0.3, P)


def test_six_footsteps_are_allowed_and_saturate_one_at_a_time():
    thetas = FootstepOrientationQP(6, 0.3, P).solve(0.0, -5.0, 0.0, "pursuer", None)
    assert thetas == pytest.approx(-P.theta_max * np.arange(1, 7))
