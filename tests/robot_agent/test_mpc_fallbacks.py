"""The IS-MPC's fallbacks, each forced by a tick crafted through the MPC's public inputs,
and what comes out: fallback 1 (the tick solved again with (7) and (9) as weighted costs)
and fallback 2 (no usable solution: the previous plan shifted by a sample, or the ZMP held
still when there is none). Every outcome is finite, counted, and the next sane tick solves
normally again."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

from robot_agent.ismpc import HalfPlane, IsMpc
from robot_agent.lip import LipState
from robot_agent.params import MpcParams
from robot_agent.timeline import Footstep, GaitTimeline

P = MpcParams()
HALF_WIDTH = P.step_width / 2
TOL = 2e-3  # m: OSQP's tolerance is 1e-3


def standing() -> GaitTimeline:
    return GaitTimeline(P, Footstep(0.0, HALF_WIDTH, 0.0, "left"), Footstep(0.0, -HALF_WIDTH, 0.0, "right"))


def walk_until_committed(mpc: IsMpc) -> tuple[GaitTimeline, LipState, object, object]:
    """Start walking straight at 0.1 m/s, closed on the LIP, until the first tick whose
    footstep 1 is committed (its swing about to land): (timeline, state, window, solution)."""
    timeline = standing()
    timeline.request(True)
    state = LipState.at_rest(np.zeros(2))
    for _ in range(200):
        window = timeline.window(P.n_footsteps)
        solution = mpc.solve(state, window, np.zeros(P.n_footsteps), 0.1, 0.0, 0.0)
        if window.committed:
            return timeline, state, window, solution
        state = state.step(solution.zmp_velocity[0], mpc.a, mpc.b)
        x, y, theta = solution.footsteps[0]
        timeline.advance(Footstep(float(x), float(y), float(theta), window.sides[0]))
    raise AssertionError("no committed tick within 2 s")


def assert_finite(solution) -> None:
    for name in ("zmp_velocity", "com", "com_velocity", "zmp", "footsteps"):
        assert np.all(np.isfinite(getattr(solution, name))), name


def zmp_outside_standing_box(zmp: np.ndarray) -> float:
    """How far the ZMP samples leave the box of a robot standing with its feet at
    (0, ±L/2): (6)'s ±x_z/2, ±y_z/2 about the midpoint, widened by half the feet's gap."""
    half = np.array([P.zmp_box_x / 2, P.zmp_box_y / 2 + HALF_WIDTH])
    return float(np.max(np.abs(zmp) - half))


def stability_left_over(state: LipState, zmp_velocity: np.ndarray) -> np.ndarray:
    """What (7) with the truncated tail leaves unmet, per axis: x_u − z0 minus
    Σ ż_i (e^{−η(i−1)δ} − e^{−ηiδ})/η. The relaxed problem's stability slack takes it."""
    i = np.arange(1, len(zmp_velocity) + 1)
    weights = (np.exp(-P.eta * (i - 1) * P.delta) - np.exp(-P.eta * i * P.delta)) / P.eta
    return state.divergent_component(P.eta) - state.zmp - weights @ zmp_velocity


def test_an_obstacle_half_plane_that_excludes_the_committed_footstep_falls_back_to_the_relaxed_problem():
    """The swing foot is about to land (footstep 1 pinned where it was planned) and (9)
    now forbids that very place: the hard problem is infeasible, the relaxed one keeps the
    pinned footstep and the ZMP box (6), and pays for (9) instead."""
    mpc = IsMpc(P)
    _, state, window, planned = walk_until_committed(mpc)
    committed = planned.footsteps[0, :2].copy()
    before = dataclasses.replace(mpc.stats, statuses=dict(mpc.stats.statuses))
    # Footsteps must satisfy −x·(f − B) ≥ 0, i.e. x ≤ committed x − 5 cm.
    wall = HalfPlane(np.array([-1.0, 0.0]), np.array([committed[0] - 0.05, 0.0]))
    solution = mpc.solve(state, window, np.zeros(P.n_footsteps), 0.1, 0.0, 0.0, wall)
    assert solution.fallback == 1
    assert mpc.stats.ticks == before.ticks + 1
    assert mpc.stats.fallbacks == before.fallbacks + 1 and mpc.stats.failures == before.failures
    assert_finite(solution)
    np.testing.assert_allclose(solution.footsteps[0, :2], committed, atol=TOL)  # the pin held
    assert solution.footsteps[0, 0] > committed[0] - 0.05 + 0.04  # and (9) gave way
    # The same tick without the contradiction solves the hard problem.
    again = mpc.solve(state, window, np.zeros(P.n_footsteps), 0.1, 0.0, 0.0)
    assert again.fallback == 0 and mpc.stats.fallbacks == before.fallbacks + 1


def test_a_divergent_state_no_zmp_can_catch_falls_back_to_the_relaxed_problem():
    """Standing, with the CoM moving forwards at 3 m/s: (7) asks for the ZMP far beyond the
    support region, which (6) forbids. The relaxed problem keeps (6) and pushes the ZMP to
    the front edge of the box, as far towards the divergent component as it may go."""
    mpc = IsMpc(P)
    window = standing().window(P.n_footsteps)
    runaway = LipState(np.zeros(2), np.array([3.0, 0.0]), np.zeros(2))
    solution = mpc.solve(runaway, window, np.zeros(P.n_footsteps), 0.0, 0.0, 0.0)
    assert solution.fallback == 1 and mpc.stats.fallbacks == 1 and mpc.stats.failures == 0
    assert_finite(solution)
    assert zmp_outside_standing_box(solution.zmp) < TOL
    assert np.max(solution.zmp[:, 0]) == pytest.approx(P.zmp_box_x / 2, abs=TOL)
    assert np.all(solution.zmp_velocity[:, 0] >= -TOL / P.delta)  # never away from the runaway
    # Only (7) in x gave way, by exactly what the plan's ZMP leaves of x_u − z0; (7) in y
    # and (9) did not.
    left_over = stability_left_over(runaway, solution.zmp_velocity)
    assert left_over[0] > 0.4  # the ZMP box lets the ZMP catch only a little of it
    assert solution.slacks[0] == pytest.approx(left_over[0], rel=1e-3)
    np.testing.assert_allclose(solution.slacks[1:], 0.0, atol=1e-6)
    # At rest again, the plan recovers within a few ticks (the first ones start warm from
    # the runaway's plan and may run out of iterations).
    at_rest = LipState.at_rest(np.zeros(2))
    fallbacks = [mpc.solve(at_rest, window, np.zeros(P.n_footsteps), 0.0, 0.0, 0.0).fallback for _ in range(5)]
    assert fallbacks[1:] == [0, 0, 0, 0] and fallbacks[0] in (0, 1)


def test_a_tick_even_the_relaxed_problem_cannot_meet_and_no_previous_plan_holds_the_zmp():
    """Standing (every footstep pinned to its nominal place) but asked for 10 m/s: the
    nominal footsteps lie 3 m ahead, outside (8)'s box about the support foot, and the
    relaxed problem does not relax (8). With no earlier plan, the ZMP is held where it is
    and the CoM predicted still."""
    mpc = IsMpc(P)
    window = standing().window(P.n_footsteps)
    state = LipState(np.array([0.01, -0.02]), np.zeros(2), np.array([0.004, -0.003]))
    before = time.perf_counter()
    solution = mpc.solve(state, window, np.array([0.1, 0.2]), 10.0, 0.0, 0.0)
    elapsed_ms = (time.perf_counter() - before) * 1e3
    assert solution.fallback == 2 and solution.iterations == 0
    assert 0.0 < solution.solve_ms <= elapsed_ms  # the time spent in the call, not a shifted plan's
    np.testing.assert_array_equal(solution.slacks, 0.0)
    assert (mpc.stats.ticks, mpc.stats.fallbacks, mpc.stats.failures) == (1, 1, 1)
    assert mpc.stats.statuses == {"primal infeasible": 2}  # the hard and the relaxed attempt
    np.testing.assert_array_equal(solution.zmp_velocity, np.zeros((P.n_samples, 2)))
    np.testing.assert_array_equal(solution.com_velocity, np.zeros((P.n_samples, 2)))
    np.testing.assert_array_equal(solution.zmp, np.tile([0.004, -0.003], (P.n_samples, 1)))
    np.testing.assert_array_equal(solution.com, np.tile([0.01, -0.02], (P.n_samples, 1)))
    np.testing.assert_array_equal(solution.footsteps, [[0.004, -0.003, 0.1], [0.004, -0.003, 0.2]])


def test_a_tick_even_the_relaxed_problem_cannot_meet_shifts_the_previous_plan_by_a_sample():
    mpc = IsMpc(P)
    timeline, state, window, previous = walk_until_committed(mpc)
    stats = (mpc.stats.fallbacks, mpc.stats.failures)
    impossible = standing().window(P.n_footsteps)  # every footstep pinned 3 m ahead, as above
    before = time.perf_counter()
    solution = mpc.solve(state, impossible, np.zeros(P.n_footsteps), 10.0, 0.0, 0.0)
    elapsed_ms = (time.perf_counter() - before) * 1e3
    assert solution.fallback == 2 and solution.iterations == 0
    assert 0.0 < solution.solve_ms <= elapsed_ms
    assert (mpc.stats.fallbacks, mpc.stats.failures) == (stats[0] + 1, stats[1] + 1)
    for name in ("zmp", "com", "com_velocity"):
        ours, theirs = getattr(solution, name), getattr(previous, name)
        np.testing.assert_array_equal(ours[:-1], theirs[1:], err_msg=name)
        np.testing.assert_array_equal(ours[-1], theirs[-1], err_msg=name)  # the last sample held
    np.testing.assert_array_equal(solution.zmp_velocity[:-1], previous.zmp_velocity[1:])
    np.testing.assert_array_equal(solution.zmp_velocity[-1], 0.0)  # and at rest
    np.testing.assert_array_equal(solution.footsteps, previous.footsteps)
    # A shifted plan shifted again: the fallback chain does not need a solved tick in between.
    twice = mpc.solve(state, impossible, np.zeros(P.n_footsteps), 10.0, 0.0, 0.0)
    assert twice.fallback == 2
    assert (mpc.stats.fallbacks, mpc.stats.failures) == (stats[0] + 2, stats[1] + 2)
    np.testing.assert_array_equal(twice.zmp[:-2], previous.zmp[2:])
    # And the walk's own next tick solves the hard problem again.
    recovered = mpc.solve(state, window, np.zeros(P.n_footsteps), 0.1, 0.0, 0.0)
    assert recovered.fallback == 0 and np.all(np.isfinite(recovered.zmp))


def test_the_relaxed_problem_lets_the_obstacle_slack_take_exactly_the_pinned_footsteps_violation():
    """The committed footstep lies 5 cm beyond (9)'s half-plane and cannot move: the
    relaxed problem's obstacle slack (one for every footstep) is then 5 cm, the least that
    lets the pinned footstep through, and footstep 2 may use it as well but no more. The
    iteration limit is lifted so that the relaxed problem converges (with the default
    limit the fallback's iterate is used as it is, see `IsMpc._solve_tick`); the stability
    slacks take what (7) leaves over, written out as in the runaway test."""
    params = dataclasses.replace(P, solver_max_iter=20000)
    mpc = IsMpc(params)
    _, state, window, planned = walk_until_committed(mpc)
    committed = planned.footsteps[0, :2].copy()
    wall = HalfPlane(np.array([-1.0, 0.0]), np.array([committed[0] - 0.05, 0.0]))
    solution = mpc.solve(state, window, np.zeros(P.n_footsteps), 0.1, 0.0, 0.0, wall)
    assert solution.fallback == 1
    margins = (solution.footsteps[:, :2] - wall.point) @ wall.normal
    assert margins[0] == pytest.approx(-0.05, abs=1e-3)  # the pin held
    assert solution.slacks[2] == pytest.approx(0.05, abs=1e-3)
    assert np.all(margins >= -solution.slacks[2] - 1e-4)
    np.testing.assert_allclose(solution.slacks[:2], stability_left_over(state, solution.zmp_velocity), atol=1e-5)
    assert np.max(np.abs(solution.slacks[:2])) < 2e-3  # (7) itself barely gave way


def test_an_iterate_stopped_by_the_iteration_limit_is_counted_as_inexact():
    """With `solver_max_iter` = 10 no attempt converges: each tick's hard problem is used
    as it stands when it nearly holds (inexact), and otherwise the relaxed problem's iterate
    is (always usable, also inexact). Every tick thus uses exactly one inexact iterate."""
    mpc = IsMpc(dataclasses.replace(P, solver_max_iter=10))
    timeline = standing()
    timeline.request(True)
    state = LipState.at_rest(np.zeros(2))
    for _ in range(5):
        window = timeline.window(P.n_footsteps)
        solution = mpc.solve(state, window, np.zeros(P.n_footsteps), 0.1, 0.0, 0.0)
        assert solution.fallback in (0, 1) and solution.iterations == 10
        state = state.step(solution.zmp_velocity[0], mpc.a, mpc.b)
        x, y, theta = solution.footsteps[0]
        timeline.advance(Footstep(float(x), float(y), float(theta), window.sides[0]))
    assert mpc.stats.inexact == mpc.stats.ticks == 5
    assert mpc.stats.statuses == {"maximum iterations reached": mpc.stats.ticks + mpc.stats.fallbacks}


def test_a_nan_state_is_refused_before_osqp_sees_it_and_the_previous_plan_is_shifted(capfd):
    """A NaN in the state (a broken estimate) makes the cost NaN: the data are refused before
    OSQP (which would keep the last tick's data and answer that), counted with the reason,
    and the tick falls back to the shifted plan; the next sane tick solves its own problem."""
    mpc = IsMpc(P)
    timeline, state, window, previous = walk_until_committed(mpc)
    capfd.readouterr()
    broken = dataclasses.replace(state, com=np.array([np.nan, state.com[1]]))
    solution = mpc.solve(broken, window, np.zeros(P.n_footsteps), 0.1, 0.0, 0.0)
    assert solution.fallback == 2 and mpc.stats.data_refused == 2  # the hard and the relaxed attempt
    assert "NaN" in mpc.stats.last_data_refusal
    np.testing.assert_array_equal(solution.zmp[:-1], previous.zmp[1:])
    assert capfd.readouterr().out == ""  # OSQP printed nothing: it never saw the data
    recovered = mpc.solve(state, window, np.zeros(P.n_footsteps), 0.1, 0.0, 0.0)
    assert recovered.fallback == 0 and mpc.stats.data_refused == 2
    # Its own problem, not the last one kept: the same tick solved by a fresh MPC agrees.
    fresh = IsMpc(P)
    _, same_state, same_window, _ = walk_until_committed(fresh)
    np.testing.assert_allclose(recovered.footsteps, fresh.solve(same_state, same_window, np.zeros(P.n_footsteps),
                                                                0.1, 0.0, 0.0).footsteps, atol=TOL)


def test_crossed_bounds_are_refused_with_the_row_and_the_solver_keeps_working():
    import scipy.sparse as sp

    from robot_agent.ismpc.qp import Qp, QpDataError

    qp = Qp(P=sp.csc_matrix(np.eye(2)), q=np.zeros(2), A=sp.csc_matrix(np.eye(2)), l=-np.ones(2), u=np.ones(2),
            verbose=False)
    with pytest.raises(QpDataError, match="row 1: lower bound 2 above upper bound 1"):
        qp.update(np.zeros(2), np.array([0.0, 2.0]), np.array([1.0, 1.0]))
    with pytest.raises(QpDataError, match=r"A\[0\] is NaN"):
        qp.update(np.zeros(2), -np.ones(2), np.ones(2), a_values=np.array([np.nan, 1.0]))
    qp.update(np.array([-4.0, 4.0]), np.array([0.5, -2.0]), np.array([3.0, 3.0]))  # min ½|x|² − 4x₀ + 4x₁
    result = qp.solve()
    np.testing.assert_allclose(result.x, [3.0, -2.0], atol=1e-3)
