import numpy as np
import pytest

from robot_agent.swing import swing_sample

LIFT, TARGET = np.array([0.0, 0.06]), np.array([0.06, 0.07])


def sample(s):
    return swing_sample(LIFT, 0.0, TARGET, 0.2, s, 0.2, 0.02)


def test_starts_and_ends_at_rest_on_the_floor():
    start, end = sample(0.0), sample(1.0)
    assert start.position == pytest.approx([0.0, 0.06, 0.0])
    assert end.position == pytest.approx([0.06, 0.07, 0.0])
    assert end.yaw == pytest.approx(0.2)
    for point in (start, end):
        assert np.allclose(point.velocity, 0.0) and point.yaw_rate == pytest.approx(0.0)


def test_apex_at_mid_swing():
    heights = [sample(s).position[2] for s in np.linspace(0, 1, 101)]
    assert max(heights) == pytest.approx(0.02) and int(np.argmax(heights)) == 50
    assert min(heights) >= 0.0


def test_velocity_is_the_derivative_of_position():
    dt = 1e-6
    for s in (0.1, 0.35, 0.5, 0.8):
        a, b = sample(s), sample(s + dt / 0.2)
        assert (b.position - a.position) / dt == pytest.approx(a.velocity, abs=1e-4)
        assert (b.yaw - a.yaw) / dt == pytest.approx(a.yaw_rate, abs=1e-4)


def test_progress_outside_the_swing_is_clamped():
    assert np.allclose(sample(-0.5).position, sample(0.0).position)
    assert np.allclose(sample(1.5).position, sample(1.0).position)


def test_yaw_blends_from_the_lift_off_yaw_to_the_target_yaw():
    """Turning from 0.3 rad to −0.2 rad: both ends, halfway (the quintic is ½ at s = ½),
    and the rate (negative, 30·s²(1−s)²·Δ/T at mid-swing: 1.875·(−0.5)/0.2)."""
    at = lambda s: swing_sample(LIFT, 0.3, TARGET, -0.2, s, 0.2, 0.02)  # noqa: E731
    assert at(0.0).yaw == pytest.approx(0.3) and at(1.0).yaw == pytest.approx(-0.2)
    assert at(0.5).yaw == pytest.approx(0.05)
    assert at(0.5).yaw_rate == pytest.approx(1.875 * -0.5 / 0.2)
    assert at(0.5).position[:2] == pytest.approx((LIFT + TARGET) / 2)
