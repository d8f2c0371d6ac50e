"""ZMP move blocking (robot_agent.ismpc.blocking): the knots, their interpolation, their
alignment with the gait's phases, and that balance imposed at the knots holds at every
sample of the plan."""

import math

import numpy as np
import pytest

from deploy.lip_walker import LipWalker
from robot_agent.ismpc.blocking import ZmpKnots
from robot_agent.params import ControllerParams, MpcParams, ParamsError
from robot_agent.velocity import VelocityCommand

DELTA = 0.01


def test_one_sample_blocks_are_the_papers_variables():
    knots = ZmpKnots(60, 1, DELTA)
    phase = knots.phase_at(1)
    assert knots.count == 60
    np.testing.assert_array_equal(phase.samples, np.arange(1, 61))
    np.testing.assert_allclose(phase.interp, np.eye(60))
    np.testing.assert_allclose(phase.hold, 0.0)
    differences = (np.eye(60) - np.eye(60, k=-1)) / DELTA
    np.testing.assert_allclose(phase.diff, differences)


@pytest.mark.parametrize("first", [1, 2, 3, 4, 5])
def test_knots_interpolate_a_ramp_exactly(first):
    knots = ZmpKnots(60, 5, DELTA)
    phase = knots.phase_at(first)
    assert knots.count == 13 and phase.samples[0] == first and phase.samples[-1] == 60
    grid = phase.samples[(phase.samples - first) % 5 == 0]
    assert np.all(np.diff(grid) == 5) and grid[-1] + 5 >= 60  # every grid point inside is a knot
    assert np.all(np.diff(phase.samples) <= 5)
    z0, slope = 0.3, -0.7  # m, m/s
    at_knots = z0 + slope * phase.times
    samples = phase.interp @ at_knots + phase.hold * z0
    np.testing.assert_allclose(samples, z0 + slope * DELTA * np.arange(1, 61), atol=1e-12)
    np.testing.assert_allclose(phase.diff @ at_knots - phase.start * z0, slope, atol=1e-9)


def test_the_knot_grid_follows_the_gait_phases():
    """Every support phase boundary inside the horizon is a knot, every tick of a walk
    that starts, turns and stops."""
    walker = LipWalker(ControllerParams())
    mpc = walker.gait.mpc
    checked = 0
    for command, seconds in ((VelocityCommand(0.1, 0.15, 0.0, False), 4.0), (VelocityCommand(0.0, 0.0, 0.0, False), 2.0)):
        for _ in range(int(seconds / DELTA)):
            out = walker.tick(command)
            phase = mpc.knots.phase(out.window)
            knot_times = phase.times
            for segment in out.window.segments:
                for boundary in (segment.start, segment.end):
                    if 1e-9 < boundary < mpc.n * DELTA - 1e-9:
                        assert np.min(np.abs(knot_times - boundary)) < 1e-9, (boundary, knot_times)
                        checked += 1
    assert checked > 500


def support_box(window, footsteps: np.ndarray, t: float) -> tuple[np.ndarray, float, np.ndarray]:
    """The ZMP box of (6) at time t from now, from the timeline's schedule and the planned
    footsteps, by the rules the MPC documents: the centre goes from footstep a to footstep
    b as the segment's α says, turned as they are; while both feet already stand on the
    floor (the current double support, or standing) the box spans both feet's centres.
    A sample on a phase boundary takes the box of the phase ending there. Returns the
    centre, the orientation and how much wider than (6)'s half extents the box is."""
    segment = next((seg for seg in window.segments if t - 1e-9 <= seg.end), window.segments[-1])
    feet = [(window.previous.x, window.previous.y, window.previous.theta),
            (window.support.x, window.support.y, window.support.theta), *map(tuple, footsteps)]
    a, b = np.array(feet[segment.a + 1]), np.array(feet[segment.b + 1])
    if segment.b == 0 and not segment.alpha0 == segment.alpha1 == 1.0:  # both feet down
        theta = 0.5 * (a[2] + b[2])
        c, s = math.cos(theta), math.sin(theta)
        gap = b[:2] - a[:2]
        widen = 0.5 * np.abs([c * gap[0] + s * gap[1], -s * gap[0] + c * gap[1]])
        return 0.5 * (a[:2] + b[:2]), theta, widen
    alpha = segment.alpha(t)
    blended = a + alpha * (b - a)
    return blended[:2], float(blended[2]), np.zeros(2)


def test_balance_at_the_knots_holds_at_every_sample_of_the_plan():
    walker = LipWalker(ControllerParams())
    mpc = walker.gait.mpc
    half = np.array([mpc.p.zmp_box_x, mpc.p.zmp_box_y]) / 2
    command = VelocityCommand(0.1, 0.15, 0.0, False)
    worst, solved = 0.0, 0
    for _ in range(800):
        out = walker.tick(command)
        sol = out.solution
        if sol.fallback:
            continue
        for t, zmp in zip(mpc.sample_times, sol.zmp):
            centre, theta, widen = support_box(out.window, sol.footsteps, t)
            c, s = math.cos(theta), math.sin(theta)
            offset = zmp - centre
            local = np.array([c * offset[0] + s * offset[1], -s * offset[0] + c * offset[1]])
            worst = max(worst, float(np.max(np.abs(local) - (half + widen))))
        solved += 1
    assert solved > 700
    assert worst < mpc.p.solver_inexact_tolerance, worst  # inside, up to the solver's tolerance


def test_the_unblocked_paper_problem_still_walks():
    walker = LipWalker(ControllerParams.from_mapping({"mpc": {"zmp_block": DELTA}}))
    assert walker.gait.mpc.lay.n == walker.gait.mpc.n
    walker.walk(0.1, 0.0, 10.0)
    assert max(walker.log.zmp_violation) == 0.0
    steady = np.array(walker.log.com_velocity[300:])
    assert math.isclose(float(np.mean(steady[:, 0])), 0.1, rel_tol=0.1)


@pytest.mark.parametrize("block", [0.015, 0.04, 0.0])
def test_blocks_that_do_not_fit_the_gait_are_rejected(block):
    with pytest.raises(ParamsError, match="mpc.zmp_block"):
        MpcParams(zmp_block=block).validate()
