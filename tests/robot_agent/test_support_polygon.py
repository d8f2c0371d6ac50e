import numpy as np
import pytest

from messages.nao import SOLE_BACK, SOLE_FRONT
from robot_agent.params import MpcParams
from robot_agent.support_polygon import distance_outside, support_region
from robot_agent.timeline import Footstep, GaitTimeline


def walking_window(ticks):
    tl = GaitTimeline(MpcParams(), Footstep(0.0, 0.0625, 0.0, "left"), Footstep(0.0, -0.0625, 0.0, "right"))
    tl.request(True)
    for _ in range(ticks):
        tl.advance(None)
    return tl.window(2)


def test_single_support_is_the_support_sole():
    window = walking_window(35)  # past the 0.3 s first weight shift: on one foot
    assert window.single_support
    region = support_region(window)
    xs = region[:, 0]
    assert xs.min() == pytest.approx(-SOLE_BACK) and xs.max() == pytest.approx(SOLE_FRONT)
    assert distance_outside(window.support.xy, region) == 0.0
    assert distance_outside(window.previous.xy, region) > 0.05


def test_double_support_spans_both_soles():
    window = walking_window(5)
    assert not window.single_support
    region = support_region(window)
    for step in (window.support, window.previous):
        assert distance_outside(step.xy, region) == 0.0


def test_a_footstep_ahead_of_the_sole_frame_shifts_the_sole_back():
    window = walking_window(35)
    shifted = support_region(window, footstep_ahead_of_sole=0.025)
    assert shifted[:, 0].max() == pytest.approx(SOLE_FRONT - 0.025)
    assert np.ptp(shifted[:, 0]) == pytest.approx(SOLE_FRONT + SOLE_BACK)
