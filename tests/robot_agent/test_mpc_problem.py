"""The IS-MPC problem (robot_agent.ismpc.problem) tick by tick, against what the paper's
equations say, written out here: the plan is the exact LIP motion (4) of its own ZMP, it
meets the stability constraint (7), its footsteps the kinematic box (8) and the obstacle
half-plane (9), pinned footsteps stay where they are pinned, and the velocity term of (5)
drives the CoM along the heading. Short and sharp, for the mutation run; the long walks are
in test_gait_lip."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_mpc_fallbacks import HALF_WIDTH, P, standing, walk_until_committed

from robot_agent.ismpc import HalfPlane, IsMpc
from robot_agent.ismpc.problem import _csc_pattern
from robot_agent.lip import LipState
from robot_agent.params import MpcParams
from robot_agent.timeline import Footstep, GaitTimeline

TOL = 2e-3  # m: OSQP's tolerance is 1e-3
ETA = P.eta


def lip_motion(state: LipState, zmp_velocity: np.ndarray, delta: float) -> tuple[np.ndarray, ...]:
    """CoM, CoM velocity and ZMP at samples 1..N under ZMP velocities held over each δ, in
    closed form: z(t) = z0 + u·t, c(t) = z(t) + (c0 − z0)·cosh(ηt) + (ċ0 − u)·sinh(ηt)/η."""
    c, v, z = state.com.copy(), state.com_velocity.copy(), state.zmp.copy()
    ch, sh = math.cosh(ETA * delta), math.sinh(ETA * delta)
    coms, velocities, zmps = [], [], []
    for u in zmp_velocity:
        c, v, z = (z + u * delta + (c - z) * ch + (v - u) * sh / ETA,
                   u + (c - z) * ETA * sh + (v - u) * ch,
                   z + u * delta)
        coms.append(c)
        velocities.append(v)
        zmps.append(z)
    return np.array(coms), np.array(velocities), np.array(zmps)


def stability_residual(state: LipState, zmp_velocity: np.ndarray, delta: float, periodic: bool = False) -> np.ndarray:
    """(7) with the ZMP at rest after the horizon (truncated tail): x_u − z0 must equal
    Σi ż_i·(e^{−η(i−1)δ} − e^{−ηiδ})/η, i.e. ∫ e^{−ηt} ż dt over the horizon; the periodic
    tail divides by 1 − e^{−ηT}. Returns the difference per axis."""
    n = len(zmp_velocity)
    i = np.arange(1, n + 1)
    weights = np.exp(-ETA * (i - 1) * delta) - np.exp(-ETA * i * delta)
    if periodic:
        weights = weights / (1.0 - math.exp(-ETA * n * delta))
    return state.divergent_component(ETA) - state.zmp - weights @ zmp_velocity / ETA


@pytest.fixture(scope="module")
def committed_tick():
    mpc = IsMpc(P)
    timeline, state, window, solution = walk_until_committed(mpc)
    return mpc, timeline, state, window, solution


def test_the_plan_is_the_exact_lip_motion_of_its_own_zmp(committed_tick):
    _, _, state, _, solution = committed_tick
    com, velocity, zmp = lip_motion(state, solution.zmp_velocity, P.delta)
    np.testing.assert_allclose(solution.com, com, atol=1e-9)
    np.testing.assert_allclose(solution.com_velocity, velocity, atol=1e-9)
    np.testing.assert_allclose(solution.zmp, zmp, atol=1e-9)
    assert solution.fallback == 0 and solution.iterations > 0 and solution.solve_ms > 0


@pytest.mark.parametrize("tail", ["truncated", "periodic"])
def test_every_solved_tick_meets_the_stability_constraint(tail):
    params = MpcParams(tail=tail)
    mpc = IsMpc(params)
    timeline = GaitTimeline(params, Footstep(0.0, HALF_WIDTH, 0.0, "left"), Footstep(0.0, -HALF_WIDTH, 0.0, "right"))
    timeline.request(True)
    state = LipState.at_rest(np.zeros(2))
    worst, solved = 0.0, 0
    for _ in range(150):
        window = timeline.window(params.n_footsteps)
        solution = mpc.solve(state, window, np.full(params.n_footsteps, 0.0), 0.1, 0.0, 0.0)
        if solution.fallback == 0:
            worst = max(worst, float(np.max(np.abs(stability_residual(state, solution.zmp_velocity, params.delta,
                                                                      tail == "periodic")))))
            solved += 1
        state = state.step(solution.zmp_velocity[0], mpc.a, mpc.b)
        x, y, theta = solution.footsteps[0]
        timeline.advance(Footstep(float(x), float(y), float(theta), window.sides[0]))
    assert solved > 130
    # An equality row: OSQP meets it far inside its 1e-3 tolerance (3e-7 here), and the
    # other tails differ from it by 1e-3.
    assert worst < 1e-4, worst


def test_the_none_tail_leaves_the_divergent_component_free(capfd):
    """Without (7) a runaway CoM is no reason to fall back: the problem stays feasible, and
    it is this tick's problem that is solved (OSQP takes the free row's bounds; a bound it
    refused would leave it solving the data it had, and print why)."""
    mpc = IsMpc(MpcParams(tail="none"))
    runaway = LipState(np.zeros(2), np.array([3.0, 0.0]), np.zeros(2))
    solution = mpc.solve(runaway, standing().window(P.n_footsteps), np.zeros(P.n_footsteps), 0.0, 0.0, 0.0)
    assert solution.fallback == 0
    assert np.max(np.abs(stability_residual(runaway, solution.zmp_velocity, P.delta))) > 0.1
    np.testing.assert_allclose(solution.footsteps[:, :2], [[0.0, -HALF_WIDTH], [0.0, HALF_WIDTH]], atol=1e-4)  # pinned
    assert capfd.readouterr() == ("", "")


def kinematic_offsets(support: Footstep, footsteps: np.ndarray, sides: tuple[str, ...]) -> np.ndarray:
    """Each footstep in the frame of its predecessor, minus the nominal ±L sideways: (8)
    asks for |x| ≤ x_f and |y| ≤ y_f (the box's half extents by default)."""
    previous = (support.x, support.y, support.theta)
    offsets = []
    for (x, y, theta), side in zip(footsteps, sides):
        c, s = math.cos(previous[2]), math.sin(previous[2])
        dx, dy = x - previous[0], y - previous[1]
        lateral = P.step_width if side == "left" else -P.step_width
        offsets.append([c * dx + s * dy, -s * dx + c * dy - lateral])
        previous = (x, y, theta)
    return np.array(offsets)


@pytest.mark.parametrize("halved", [False, True])
def test_turning_footsteps_stay_in_the_kinematic_box_and_the_box_binds(halved):
    """Asked for 0.3 m/s (three times what (8) allows), turning: every planned footstep
    is in its predecessor's box, and the steps forwards press against its edge. With
    `footstep_box_halved` the box's half extents are half of x_f^max and y_f^max."""
    params = dataclasses.replace(P, footstep_box_halved=halved)
    half = np.array([P.footstep_box_x, P.footstep_box_y]) / (2.0 if halved else 1.0)
    mpc = IsMpc(params)
    timeline = standing()
    timeline.request(True)
    state = LipState.at_rest(np.zeros(2))
    worst, forward = -math.inf, 0.0
    for k in range(200):
        window = timeline.window(P.n_footsteps)
        thetas = window.support.theta + np.array([0.05, 0.1])
        solution = mpc.solve(state, window, thetas, 0.3, 0.15, window.support.theta)
        if solution.fallback == 0 and window.single_support:
            offsets = kinematic_offsets(window.support, solution.footsteps, window.sides)
            worst = max(worst, float(np.max(np.abs(offsets) - half)))
            forward = max(forward, float(np.max(offsets[:, 0])))
        state = state.step(solution.zmp_velocity[0], mpc.a, mpc.b)
        x, y, theta = solution.footsteps[0]
        timeline.advance(Footstep(float(x), float(y), float(theta), window.sides[0]))
    assert worst < TOL, worst
    assert forward > half[0] - TOL


def test_standing_footsteps_are_pinned_to_their_nominal_places():
    """No footstep lands while standing: each is pinned beside the one before, L apart."""
    mpc = IsMpc(P)
    window = standing().window(P.n_footsteps)
    solution = mpc.solve(LipState.at_rest(np.zeros(2)), window, np.zeros(P.n_footsteps), 0.0, 0.0, 0.0)
    assert solution.fallback == 0
    # Left foot supports (at +L/2): footstep 1 is the right foot at −L/2, footstep 2 the left again.
    np.testing.assert_allclose(solution.footsteps[:, :2], [[0.0, -HALF_WIDTH], [0.0, HALF_WIDTH]], atol=1e-6)
    np.testing.assert_allclose(solution.zmp, 0.0, atol=TOL)  # standing still: the ZMP stays


def test_a_committed_footstep_stays_where_it_was_planned_whatever_the_command(committed_tick):
    """Once footstep 1 is committed, turning the command round (walk backwards) moves
    footstep 2, not footstep 1, until it lands."""
    mpc, timeline, state, window, planned = committed_tick
    committed = planned.footsteps[0, :2].copy()
    back = mpc.solve(state, window, np.zeros(P.n_footsteps), -0.1, 0.0, 0.0)
    assert back.fallback == 0
    np.testing.assert_allclose(back.footsteps[0, :2], committed, atol=TOL)
    assert back.footsteps[1, 0] < planned.footsteps[1, 0] - 0.02


@pytest.mark.parametrize("tilt", [0.0, 0.4])
def test_the_obstacle_half_plane_moves_only_the_footsteps_it_forbids(tilt):
    """(9) 2 cm behind the planned footstep 2, facing backwards (turned by `tilt` towards
    footstep 1's side, so that both of its components count): footstep 2 comes to its
    boundary, footstep 1 (committed, and on the allowed side) stays. Each case builds its
    own MPC: the mutation run credits construction code only to the test that ran it."""
    mpc = IsMpc(P)
    _, state, window, planned = walk_until_committed(mpc)
    f1, f2 = planned.footsteps[0, :2], planned.footsteps[1, :2]
    turn = tilt * math.copysign(1.0, f1[1] - f2[1])
    normal = -np.array([math.cos(turn), -math.sin(turn)])
    wall = HalfPlane(normal, f2 + 0.02 * normal)
    assert (f1 - wall.point) @ normal > 0.01  # footstep 1 is allowed
    solution = mpc.solve(state, window, np.zeros(P.n_footsteps), 0.1, 0.0, 0.0, wall)
    assert solution.fallback == 0
    margins = (solution.footsteps[:, :2] - wall.point) @ wall.normal
    assert margins[1] == pytest.approx(0.0, abs=TOL)
    assert margins[0] > 0.0
    np.testing.assert_allclose(solution.footsteps[0, :2], f1, atol=TOL)


@pytest.mark.parametrize(("heading", "k_vel"), [(0.0, (10.0, 10.0)), (math.pi / 2, (10.0, 10.0)), (-2.5, (10.0, 10.0)),
                                              (math.pi / 2, (10.0, 3.0)), (0.0, (3.0, 10.0))])
def test_the_velocity_term_drives_the_com_along_the_heading(heading, k_vel):
    """(5)'s k_vel,x (ẋc − v cos θ)² + k_vel,y (ẏc − v sin θ)²: with both feet turned to θ,
    from 2 s to 3 s of walking the CoM moves along θ at about v̄ (the cost weighs it against
    ZMP motion), also when the two axes' weights differ."""
    c, s = math.cos(heading), math.sin(heading)
    side = np.array([-s, c]) * HALF_WIDTH
    params = dataclasses.replace(P, k_vel_x=k_vel[0], k_vel_y=k_vel[1])
    mpc = IsMpc(params)
    timeline = GaitTimeline(P, Footstep(*side, heading, "left"), Footstep(*-side, heading, "right"))
    timeline.request(True)
    state = LipState.at_rest(np.zeros(2))
    velocities = []
    for k in range(300):
        window = timeline.window(P.n_footsteps)
        solution = mpc.solve(state, window, np.full(P.n_footsteps, heading), 0.1, 0.0, heading)
        state = state.step(solution.zmp_velocity[0], mpc.a, mpc.b)
        x, y, theta = solution.footsteps[0]
        timeline.advance(Footstep(float(x), float(y), float(theta), window.sides[0]))
        if k >= 200:
            velocities.append(state.com_velocity.copy())
    mean = np.mean(velocities, axis=0)
    # A lighter weight on the axis walked along tracks less closely (0.076 m/s for k_vel = 3).
    assert mean @ [c, s] == pytest.approx(0.1, rel=0.2 if k_vel[0] == k_vel[1] else 0.3)
    assert abs(mean @ [-s, c]) < 0.02  # no drift sideways on average


def test_every_attempt_is_counted_by_its_solver_status(committed_tick):
    mpc = committed_tick[0]
    attempts = mpc.stats.ticks + mpc.stats.fallbacks  # a fallback tick tries twice
    assert sum(mpc.stats.statuses.values()) == attempts
    assert mpc.stats.statuses.get("solved", 0) > 0


def rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def previewed_footsteps(window, solution, v: float, omega: float, params: MpcParams) -> dict[int, np.ndarray]:
    """Every footstep the window names, by index (−1 the previous support foot, 0 the
    support foot, 1..M the plan's, beyond M the preview): each previewed footstep lies v·Ts
    ahead of the one before along that one's heading and L to its side, and turns ω·Ts
    further (a final footstep lands beside the one before)."""
    feet = {-1: np.array(window.previous.xy), 0: np.array(window.support.xy)}
    headings = {-1: window.previous.theta, 0: window.support.theta}
    m = len(solution.footsteps)
    for j in range(1, len(window.sides) + 1):
        if j <= m:
            feet[j], headings[j] = solution.footsteps[j - 1, :2], solution.footsteps[j - 1, 2]
            continue
        final = window.final_index is not None and j >= window.final_index
        forward = 0.0 if final else v * params.step_duration
        lateral = params.step_width if window.sides[j - 1] == "left" else -params.step_width
        feet[j] = feet[j - 1] + rotation(headings[j - 1]) @ np.array([forward, lateral])
        headings[j] = headings[j - 1] + omega * params.step_duration
    return feet


def support_centre(window, feet: dict[int, np.ndarray], times: np.ndarray) -> np.ndarray:
    """The centre of the support region at each time: over a segment it moves linearly
    from lerp(f_a, f_b, α0) to lerp(f_a, f_b, α1); after the last segment it stays."""
    knots, values = [], []
    for seg in window.segments:
        for t, alpha in ((seg.start, seg.alpha0), (seg.end, seg.alpha1)):
            knots.append(t)
            values.append(feet[seg.a] + alpha * (feet[seg.b] - feet[seg.a]))
    knots, values = np.array(knots), np.array(values)
    return np.column_stack([np.interp(times, knots, values[:, axis]) for axis in (0, 1)])


def anticipative_residual(state: LipState, solution, window, v: float, omega: float, params: MpcParams) -> np.ndarray:
    """(7) in its integral form, x_u = η ∫_0^∞ e^{−ηt} z(t) dt, with z the plan's ZMP
    (linear between samples) over the horizon T and the centre of the previewed footsteps
    after it (the anticipative tail), by quadrature: x_u minus the integral, per axis."""
    eta, delta, n = params.eta, params.delta, params.n_samples
    horizon, step = n * delta, 5e-4
    inside = np.linspace(0.0, horizon, int(round(horizon / step)) + 1)
    samples = delta * np.arange(n + 1)
    zmp = np.vstack([state.zmp, solution.zmp])
    z = np.column_stack([np.interp(inside, samples, zmp[:, axis]) for axis in (0, 1)])
    after = np.linspace(horizon, horizon + 30.0 / eta, int(round(30.0 / eta / step)) + 1)  # e^{−30}: the rest
    centre = support_centre(window, previewed_footsteps(window, solution, v, omega, params), after)
    integral = (np.trapezoid(np.exp(-eta * inside)[:, None] * z, inside, axis=0)
                + np.trapezoid(np.exp(-eta * after)[:, None] * centre, after, axis=0))
    return state.divergent_component(eta) - eta * integral


def test_the_anticipative_tail_meets_the_stability_constraint_with_the_previewed_footsteps():
    """With `tail = "anticipative"` the ZMP, after the horizon, follows the centre of the
    footsteps previewed beyond it (as the gait asks the timeline for M + preview_steps of
    them). Walking and turning, every solved tick meets (7) in its integral form, with that
    centre written out from the footsteps and the timeline's segments; the truncated tail's
    (7) is off by 1e-4 to 1e-3 on the same ticks."""
    params = MpcParams(tail="anticipative")
    v, omega = 0.1, 0.3
    mpc = IsMpc(params)
    timeline = standing()
    timeline.request(True)
    state = LipState.at_rest(np.zeros(2))
    worst, truncated_off, checked = 0.0, math.inf, 0
    for k in range(90):
        window = timeline.window(params.n_footsteps + params.preview_steps)
        thetas = window.support.theta + omega * params.step_duration * np.arange(1, params.n_footsteps + 1)
        solution = mpc.solve(state, window, thetas, v, omega, window.support.theta)
        if solution.fallback == 0 and k % 3 == 0:
            worst = max(worst, float(np.max(np.abs(anticipative_residual(state, solution, window, v, omega, params)))))
            truncated_off = min(truncated_off, float(np.max(np.abs(
                stability_residual(state, solution.zmp_velocity, params.delta)))))
            checked += 1
        state = state.step(solution.zmp_velocity[0], mpc.a, mpc.b)
        x, y, theta = solution.footsteps[0]
        timeline.advance(Footstep(float(x), float(y), float(theta), window.sides[0]))
    assert checked > 25
    assert worst < 1e-5, worst
    assert truncated_off > 5e-5, truncated_off  # the tail matters on every tick checked


@pytest.mark.parametrize("push", [0.5, 2.0, -2.3])
def test_the_zmp_box_of_rotated_feet_is_rotated_with_them(push):
    """Standing with both feet turned by 0.6 rad about the origin, the CoM running away
    at 3 m/s in a direction `push` rad from the feet's heading: the relaxed problem drives
    the ZMP into the corner of (6)'s box on that side. The box, from geometry: centred
    between the feet, along their heading ±x_z/2, across ±(y_z/2 + L/2) (it spans both
    soles, see `SupportPlan.regions`)."""
    theta = 0.6
    turn = rotation(theta)
    timeline = GaitTimeline(P, Footstep(*(turn @ [0.0, HALF_WIDTH]), theta, "left"),
                            Footstep(*(turn @ [0.0, -HALF_WIDTH]), theta, "right"))
    mpc = IsMpc(P)
    runaway = LipState(np.zeros(2), 3.0 * rotation(theta + push) @ [1.0, 0.0], np.zeros(2))
    solution = mpc.solve(runaway, timeline.window(P.n_footsteps), np.full(P.n_footsteps, theta), 0.0, 0.0, theta)
    assert solution.fallback == 1
    half = np.array([P.zmp_box_x / 2, P.zmp_box_y / 2 + HALF_WIDTH])
    in_feet_frame = solution.zmp @ turn  # Rᵀ z per sample
    assert np.max(np.abs(in_feet_frame) - half) < TOL
    corner = half * np.sign([math.cos(push), math.sin(push)])
    np.testing.assert_allclose(in_feet_frame[-1], corner, atol=TOL)


def test_the_anticipative_tail_holds_a_robot_standing_away_from_the_origin():
    """Standing at rest over the midpoint of feet placed away from the origin: after the
    horizon the ZMP is at that midpoint (the centre of both feet), and every solved plan
    meets (7) in its integral form with that centre written out."""
    params = MpcParams(tail="anticipative")
    middle = np.array([1.0, 0.5])
    timeline = GaitTimeline(params, Footstep(*(middle + [0.0, HALF_WIDTH]), 0.0, "left"),
                            Footstep(*(middle - [0.0, HALF_WIDTH]), 0.0, "right"))
    window = timeline.window(params.n_footsteps + params.preview_steps)
    state = LipState.at_rest(middle)
    solution = IsMpc(params).solve(state, window, np.zeros(params.n_footsteps), 0.0, 0.0, 0.0)
    assert solution.fallback == 0
    assert np.max(np.abs(anticipative_residual(state, solution, window, 0.0, 0.0, params))) < 1e-5


def test_the_zmp_stays_on_the_support_foot_from_the_first_knot_of_its_single_support():
    """From standing, the first weight shift ends where single support on the support foot
    begins: the ZMP knot on that boundary takes the support foot's box (6), not the wider
    box of both feet that ends there, so every planned sample of that single support lies
    within ±x_z/2, ±y_z/2 of the support foot."""
    mpc = IsMpc(P)
    timeline = standing()
    timeline.request(True)
    state = LipState.at_rest(np.zeros(2))
    times = P.delta * np.arange(1, P.n_samples + 1)
    half = np.array([P.zmp_box_x / 2, P.zmp_box_y / 2])
    worst, checked = -math.inf, 0
    for _ in range(30):  # the first weight shift lasts 0.3 s
        window = timeline.window(P.n_footsteps)
        solution = mpc.solve(state, window, np.zeros(P.n_footsteps), 0.1, 0.0, 0.0)
        on_support = [seg for seg in window.segments if (seg.a, seg.b, seg.alpha0, seg.alpha1) == (-1, 0, 1.0, 1.0)][0]
        inside = (times >= on_support.start - 1e-9) & (times <= on_support.end + 1e-9)
        if solution.fallback == 0 and inside.any():
            worst = max(worst, float(np.max(np.abs(solution.zmp[inside] - window.support.xy) - half)))
            checked += 1
        state = state.step(solution.zmp_velocity[0], mpc.a, mpc.b)
        x, y, theta = solution.footsteps[0]
        timeline.advance(Footstep(float(x), float(y), float(theta), window.sides[0]))
    assert checked > 20
    assert worst < 1e-4, worst


@pytest.mark.parametrize("omega", [2.0, -2.0])
def test_the_velocity_reference_turns_with_omega_over_the_horizon(omega):
    """(5)'s reference v (cos(θ + iωδ), sin(θ + iωδ)): with a ZMP box so wide that
    nothing but the cost shapes the plan, the planned CoM velocity turns at ω over the
    horizon, from the heading θ = 0.5 rad."""
    params = dataclasses.replace(P, zmp_box_x=1.0, zmp_box_y=1.0)
    heading = 0.5
    solution = IsMpc(params).solve(LipState.at_rest(np.zeros(2)), standing().window(P.n_footsteps),
                                   np.zeros(P.n_footsteps), 0.1, omega, heading)
    assert solution.fallback == 0
    samples = np.arange(20, 51)  # 0.21 s to 0.51 s: the CoM has caught up with the reference
    direction = np.arctan2(solution.com_velocity[samples, 1], solution.com_velocity[samples, 0])
    reference = heading + omega * P.delta * (samples + 1)
    assert np.max(np.abs(direction - reference)) < 0.15


def test_the_solver_prints_nothing(capfd):
    """A 100 Hz loop must not write to the terminal: OSQP runs quiet."""
    mpc = IsMpc(P)
    mpc.solve(LipState.at_rest(np.zeros(2)), standing().window(P.n_footsteps), np.zeros(P.n_footsteps), 0.0, 0.0, 0.0)
    out, err = capfd.readouterr()
    assert (out, err) == ("", "")


def test_a_sparsity_pattern_with_a_duplicate_entry_is_refused():
    with pytest.raises(AssertionError, match=r"^duplicate entries in the IS-MPC sparsity pattern$"):
        _csc_pattern(np.array([0, 1, 0]), np.array([0, 1, 0]), (2, 2))


def test_the_solve_time_is_the_clocks_reading_from_the_ticks_start_to_its_plan_in_ms():
    """`solve_ms` is what the injected clock (seconds) reads across the tick, in ms: here a
    clock that moves on by 0.25 s at each reading, so one tick's update and solve span it."""
    readings = iter(0.25 * np.arange(1000))
    mpc = IsMpc(P, clock=lambda: float(next(readings)))
    window = standing().window(P.n_footsteps)
    solution = mpc.solve(LipState.at_rest(np.zeros(2)), window, np.zeros(P.n_footsteps), 0.0, 0.0, 0.0)
    assert solution.fallback == 0
    assert solution.solve_ms == 250.0

