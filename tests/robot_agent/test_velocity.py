import math

import numpy as np
import pytest

from messages.angles import wrap_angle
from robot_agent.params import VelocityParams
from robot_agent.velocity import LineOfSight, VelocityCommand, VelocityLaw


def test_pursuer_steers_at_the_line_of_sight_with_gain_k():
    law = VelocityLaw("pursuer", VelocityParams())
    cmd = law.update(LineOfSight(bearing=0.5))
    assert cmd.v == pytest.approx(0.1)
    assert cmd.omega == pytest.approx(0.2 * 0.5)


def test_pursuer_heading_error_decays_with_gain_k():
    """A unicycle chasing a distant fixed target: the bearing error decays as e^{-k t}."""
    law = VelocityLaw("pursuer", VelocityParams(k=0.2, v_bar=0.0))
    target = np.array([1000.0, 0.0])
    theta, dt, errors = 1.0, 0.01, []
    for _ in range(1000):
        bearing = wrap_angle(math.atan2(target[1], target[0]) - theta)
        errors.append(bearing)
        theta += law.update(LineOfSight(bearing)).omega * dt
    assert errors[-1] == pytest.approx(errors[0] * math.exp(-0.2 * 10.0), rel=1e-2)


def test_evader_is_idle_outside_its_safety_area_and_evades_inside():
    law = VelocityLaw("evader", VelocityParams(safety_radius=1.0))
    idle = law.update(LineOfSight(bearing=0.0, range=1.5))
    assert (idle.v, idle.omega, idle.evading) == (0.0, 0.0, False)
    cmd = law.update(LineOfSight(bearing=0.0, range=0.9))
    assert cmd.evading and cmd.v == pytest.approx(-0.1)
    # Pursuer dead ahead (bearing 0): θaim = π, θeva = π/2, so the evader turns left and,
    # walking backwards, moves to its right: orthogonal to the line of sight.
    assert cmd.heading_error == pytest.approx(math.pi / 2)
    # Evasion is latched by default, like assumption A1 (the evader aborts its task).
    assert law.update(LineOfSight(bearing=0.0, range=5.0)).evading


def test_evader_aligns_its_motion_orthogonally_to_the_line_of_sight():
    law = VelocityLaw("evader", VelocityParams(safety_radius=10.0))
    for bearing in (-2.0, -0.3, 0.4, 2.5):
        err = law.update(LineOfSight(bearing, range=1.0)).heading_error
        motion = err + math.pi  # walking backwards once aligned (θ = θeva)
        assert abs(math.cos(motion - bearing)) == pytest.approx(0.0, abs=1e-12)


def test_release_radius_ends_evasion():
    law = VelocityLaw("evader", VelocityParams(safety_radius=1.0, release_radius=2.0))
    law.update(LineOfSight(0.0, 0.5))
    assert not law.update(LineOfSight(0.0, 2.5)).evading


def test_no_line_of_sight_means_no_steering():
    cmd = VelocityLaw("pursuer", VelocityParams()).update(None)
    assert cmd.omega == 0.0 and cmd.v > 0


def test_unknown_role_is_rejected():
    with pytest.raises(ValueError, match="role"):
        VelocityLaw("hunter", VelocityParams())


def test_commands_are_exactly_the_laws_values_in_every_branch():
    """Every field of the command in each branch: idle, evading without a line of sight
    (walks on backwards, no steering), pursuing without one, and with one."""
    params = VelocityParams(safety_radius=1.0)
    evader = VelocityLaw("evader", params)
    assert evader.update(LineOfSight(0.3, range=1.5)) == VelocityCommand(0.0, 0.0, 0.0, False)
    assert evader.update(None) == VelocityCommand(0.0, 0.0, 0.0, False)  # no measurement: still idle
    assert evader.update(LineOfSight(0.3, range=None)) == VelocityCommand(0.0, 0.0, 0.0, False)
    evader.update(LineOfSight(0.0, range=0.5))
    lost = evader.update(None)
    assert lost == VelocityCommand(-0.1, 0.0, 0.0, True) and lost.evading is True
    assert evader.update(LineOfSight(0.2, range=None)).evading is True  # no range: the latch holds
    pursuer = VelocityLaw("pursuer", params)
    blind = pursuer.update(None)
    assert blind == VelocityCommand(0.1, 0.0, 0.0, False) and blind.evading is False
    seen = pursuer.update(LineOfSight(-0.4))
    assert seen == VelocityCommand(0.1, pytest.approx(-0.08), pytest.approx(-0.4), False) and seen.evading is False


def test_the_trigger_radii_are_strict():
    """The pursuer enters the safety area when closer than its radius (at exactly the
    radius it has not), and the evader is released only beyond the release radius."""
    law = VelocityLaw("evader", VelocityParams(safety_radius=1.0, release_radius=2.0))
    assert not law.update(LineOfSight(0.0, range=1.0)).evading
    assert law.update(LineOfSight(0.0, range=1.0 - 1e-9)).evading
    assert law.update(LineOfSight(0.0, range=2.0)).evading  # on the release radius: still evading
    released = law.update(LineOfSight(0.0, range=2.0 + 1e-9))
    assert released.evading is False and law.evading is False
    assert VelocityLaw("evader", VelocityParams()).evading is False


def test_omega_is_clamped_to_omega_max_both_ways():
    law = VelocityLaw("pursuer", VelocityParams(k=2.0, omega_max=0.5))
    assert law.update(LineOfSight(1.0)).omega == 0.5
    assert law.update(LineOfSight(-1.0)).omega == -0.5
    assert law.update(LineOfSight(0.2)).omega == pytest.approx(0.4)


@pytest.mark.parametrize("angle, wrapped", [(0.0, 0.0), (math.pi, -math.pi), (-math.pi, -math.pi),
                                            (3 * math.pi / 2, -math.pi / 2), (-7.0, -7.0 + 2 * math.pi)])
def test_wrap_angle_lands_in_minus_pi_to_pi(angle, wrapped):
    assert wrap_angle(angle) == pytest.approx(wrapped, abs=1e-12)


def motion_from_pursuer(law: VelocityLaw, bearing: float, distance: float) -> float:
    """The angle (rad) between the evader's way, once aligned (walking backwards along
    θeva + π), and the direction straight away from the pursuer (θaim = bearing + π)."""
    error = law.update(LineOfSight(bearing, range=distance)).heading_error
    return abs(wrap_angle(error + math.pi - (bearing + math.pi)))


@pytest.mark.parametrize("bearing", [-2.0, 0.0, 0.7, 3.0])
def test_the_extended_evader_turns_from_abeam_towards_straight_away_as_the_pursuer_nears(bearing):
    """Defaults: flee_distance 0.7 m, flee_full_distance 0.5 m, flee_max_angle π/3. Beyond
    0.7 m the way is abeam (90° from straight away from the pursuer), as in the paper; at
    0.5 m and nearer it is 30° from straight away; halfway between, 60°."""
    params = VelocityParams(safety_radius=10.0)
    assert (params.flee_distance, params.flee_full_distance, params.flee_max_angle) == (0.7, 0.5, math.pi / 3)
    for distance, expected in ((0.9, 90), (0.7, 90), (0.6, 60), (0.5, 30), (0.3, 30)):
        law = VelocityLaw("evader", params)
        assert motion_from_pursuer(law, bearing, distance) == pytest.approx(math.radians(expected), abs=1e-9)


def test_a_flee_angle_of_a_right_angle_is_refused_and_below_it_sets_the_way():
    """flee_max_angle π/2 would put the pursuer right behind (a straight chase at constant
    distance): refused. Any smaller value is the angle turned at flee_full_distance."""
    from robot_agent.params.errors import ParamsError

    with pytest.raises(ParamsError, match="velocity.flee_max_angle"):
        VelocityParams(flee_max_angle=math.pi / 2).validate()
    law = VelocityLaw("evader", VelocityParams(safety_radius=10.0, flee_max_angle=1.4))
    assert motion_from_pursuer(law, 0.3, 0.4) == pytest.approx(math.pi / 2 - 1.4, abs=1e-9)


def test_the_papers_evader_stays_abeam_however_near_the_pursuer():
    law = VelocityLaw("evader", VelocityParams(safety_radius=10.0, evasion_side="paper"))
    for distance in (0.9, 0.5, 0.36):
        assert motion_from_pursuer(law, 0.4, distance) == pytest.approx(math.pi / 2, abs=1e-12)
    assert law.flee_angle(0.36) == 0.0


def test_flee_distances_are_checked():
    from robot_agent.params.errors import ParamsError

    with pytest.raises(ParamsError, match="velocity.flee_distance"):
        VelocityParams(flee_distance=0.4, flee_full_distance=0.5).validate()
    with pytest.raises(ParamsError, match="velocity.flee_full_distance"):
        VelocityParams(flee_full_distance=0.0).validate()


def chase(seconds: float, start: float, **settings) -> tuple[float, float]:
    """Two unicycles under laws (1)-(2), integrated here (Euler, 10 ms): the pursuer at the
    origin heading at the evader, ``start`` m ahead of it and facing it, evading from the
    first tick. Returns the least and the last distance."""
    params = VelocityParams(safety_radius=10.0, **settings)
    pursuer, evader = VelocityLaw("pursuer", params), VelocityLaw("evader", params)
    robots = [np.array([0.0, 0.0, 0.0]), np.array([start, 0.0, math.pi])]
    least, dt = math.inf, 0.01
    for _ in range(int(round(seconds / dt))):
        (px, py, pt), (ex, ey, et) = robots
        distance = math.hypot(ex - px, ey - py)
        least = min(least, distance)
        commands = (pursuer.update(LineOfSight(wrap_angle(math.atan2(ey - py, ex - px) - pt))),
                    evader.update(LineOfSight(wrap_angle(math.atan2(py - ey, px - ex) - et), distance)))
        for robot, command in zip(robots, commands):
            robot += dt * np.array([command.v * math.cos(robot[2]), command.v * math.sin(robot[2]), command.omega])
    return least, distance


def test_from_half_a_metre_the_extended_evader_gives_up_less_and_returns_to_the_cycle():
    """Started 0.5 m apart, the pursuer heading straight at the evader: the paper's evader,
    abeam, lets the pursuer come to 0.46 m before the cycle (0.90 m) takes them apart; the
    extended one, turned 60° away, to 0.495 m, and it is back on the cycle within 60 s. With
    the way turned almost straight away (1.5 rad) the two run in a line at about the start's
    distance instead: still under 0.6 m after 60 s."""
    paper_least, paper_last = chase(60.0, 0.5, evasion_side="paper")
    least, last = chase(60.0, 0.5)
    line_least, line_last = chase(60.0, 0.5, flee_max_angle=1.5)
    assert paper_least < 0.47 and paper_last == pytest.approx(0.90, abs=0.02)
    assert least > 0.49 and last == pytest.approx(0.90, abs=0.02)
    assert line_least > 0.49 and line_last < 0.6
