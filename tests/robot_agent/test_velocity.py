import math

import numpy as np
import pytest

from messages.angles import wrap_angle
from robot_agent.params import VelocityParams
from robot_agent.velocity import LineOfSight, VelocityLaw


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
