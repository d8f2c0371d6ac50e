"""The intrinsically stable MPC (4)-(9) as one OSQP problem, Section IV-B.

Cost (5): Σi (ż_x)² + k_vel,x (ẋc − v cos(θ + iωδ))² + the same for y, where θ is the
robot's heading in the odometry frame (the paper writes it in the robot frame, θ = 0).
A small regularisation pulls footsteps towards nominal ones; (5) does not involve the
footsteps, so without it the ones the horizon does not constrain would be arbitrary.

The decision variables are the paper's (footsteps, and the ZMP velocities through the
ZMP positions they integrate to, see `layout`), with the ZMP velocity held over blocks
of samples (`blocking`; `mpc.zmp_block = delta` is the paper's problem exactly);
predicted CoM states are eliminated through the exact model (4). The sparsity pattern
is built once; the Hessian takes one of b precomputed values (one per position of the
block grid); each tick updates A's values, the bounds and the linear cost, and
warm-starts from the previous solution moved on by one sample. Each solve has an iteration
limit (deterministic, unlike a time limit) so a hard tick cannot overrun the control
period; an iterate it stops is used when it nearly satisfies the constraints (inexact).
If the QP is infeasible or does not get there, the tick is solved again with (7) and (9)
as heavily weighted costs (fallback 1); if even that yields nothing finite, the previous
plan is shifted by one sample (fallback 2). Every fallback is counted; the MPC never
raises on a bad tick and never returns non-finite numbers.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import osqp
import scipy.sparse as sp

from robot_agent.ismpc.blocking import KnotPhase, ZmpKnots
from robot_agent.ismpc.constraints import (
    HalfPlane,
    KinematicFeasibility,
    MpcTick,
    ObstacleAvoidance,
    Pins,
    Stability,
    ZmpBalance,
)
from robot_agent.ismpc.layout import AXES, VariableLayout
from robot_agent.ismpc.qp import Qp, QpDataError
from robot_agent.ismpc.support import SupportPlan, plan_support
from robot_agent.lip import LipState, Prediction, discrete_lip
from robot_agent.params import MpcParams
from robot_agent.timeline import GaitWindow

SOLVED = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)


@dataclass(frozen=True)
class MpcSolution:
    zmp_velocity: np.ndarray  # (N, 2): ż over samples 1..N; apply the first
    com: np.ndarray  # (N, 2) predicted CoM at samples 1..N
    com_velocity: np.ndarray  # (N, 2)
    zmp: np.ndarray  # (N, 2)
    footsteps: np.ndarray  # (M, 3): x, y, θ of footsteps 1..M
    fallback: int  # 0 solved, 1 relaxed (7)/(9), 2 previous plan shifted
    iterations: int
    solve_ms: float  # update + solve, wall clock
    # How far the relaxed problem (fallback 1) gave way: the slacks of (7) in x and y (the
    # amount added to Σ k_i ż_i) and of (9) (the distance a footstep may lie beyond the
    # half-plane). The solver's values when solved (pinned to 0 unless fallback 1); zeros
    # for a shifted plan (fallback 2).
    slacks: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass
class MpcStats:
    ticks: int = 0
    fallbacks: int = 0  # ticks that needed fallback 1 or 2
    failures: int = 0  # ticks that needed fallback 2
    inexact: int = 0  # solves stopped by the iteration limit and used as they were
    statuses: dict[str, int] = field(default_factory=dict)
    data_refused: int = 0  # solves not tried: the problem built had a NaN or crossed bounds
    last_data_refusal: str | None = None


class IsMpc:
    def __init__(self, params: MpcParams, clock: Callable[[], float] = time.perf_counter) -> None:
        """`clock` (seconds) times each tick's update and solve, `MpcSolution.solve_ms`."""
        params.validate()
        self.p = params
        self._clock = clock
        self.n = params.n_samples
        self.knots = ZmpKnots(self.n, params.block_samples, params.delta)
        self.lay = VariableLayout(self.knots.count, params.n_footsteps)
        self.a, self.b = discrete_lip(params.eta, params.delta)
        self.pred = Prediction.build(self.a, self.b, self.n)
        self.sample_times = params.delta * np.arange(1, self.n + 1)
        self._k_vel = np.array([params.k_vel_x, params.k_vel_y])
        # CoM and CoM velocity over the horizon in one product each (`_unpack`).
        self._com_from_state = np.vstack(self.pred.from_state[:2])
        self._com_from_inputs = np.vstack(self.pred.from_inputs[:2])
        self.stats = MpcStats()
        self._families = [
            ZmpBalance(self.lay, params),
            Stability(self.lay, params, self.knots),
            KinematicFeasibility(self.lay, params),
            ObstacleAvoidance(self.lay),
            Pins(self.lay),
        ]
        self._build()
        self._previous: MpcSolution | None = None
        self._last_x: np.ndarray | None = None
        self._last_y: np.ndarray | None = None
        self._last_support = None
        self._last_phase: KnotPhase | None = None
        self._last_z0: np.ndarray | None = None
        self._zmp_rows = self._row_slices[0]

    # -- construction -------------------------------------------------------------------

    def _build(self) -> None:
        rows, cols, offset, entries = [], [], 0, 0
        self._entry_slices, self._row_slices = [], []
        for fam in self._families:
            r, c = fam.pattern()
            self._entry_slices.append(slice(entries, entries + len(r)))
            self._row_slices.append(slice(offset, offset + fam.n_rows))
            rows.append(r + offset)
            cols.append(c)
            offset += fam.n_rows
            entries += len(r)
        self._a_template, self._csc_perm = _csc_pattern(np.concatenate(rows), np.concatenate(cols), (offset, self.lay.size))
        self._values = np.zeros(len(self._csc_perm))
        self._lower = np.zeros(offset)
        self._upper = np.zeros(offset)

        p, lay = self.p, self.lay
        # Cost (5) in the ZMP knots: ż = Dₖ z − w with Dₖ = `KnotPhase.diff` and w the
        # current ZMP's share; ẋc = Γ ż + (terms of the state) = Gₖ z + (the rest), Gₖ = Γ Dₖ.
        # Dₖ depends on where the block grid sits, so the Hessian has one value per phase.
        gamma = self.pred.from_inputs[1]
        phases = self.knots.phases()
        self._gains = {ph.first: gamma @ ph.diff for ph in phases}
        # How the current ZMP enters the linear cost, per phase: Dₖᵀ·start and Γ·start.
        self._z0_terms = {ph.first: (ph.diff.T @ ph.start, gamma @ ph.start) for ph in phases}
        tail = np.concatenate([
            np.full(2 * lay.m, 2.0 * p.footstep_regularization),
            np.full(3, 2.0 * p.fallback_weight),
        ])
        upper = np.triu_indices(lay.n)
        p_rows = np.concatenate([upper[0] + axis * lay.n for axis in AXES] + [np.arange(2 * lay.n, lay.size)])
        p_cols = np.concatenate([upper[1] + axis * lay.n for axis in AXES] + [np.arange(2 * lay.n, lay.size)])
        # One fixed pattern (the full upper triangle of each axis' block) for every phase,
        # as OSQP's update needs; the values come in that pattern's CSC order.
        p_template, p_perm = _csc_pattern(p_rows, p_cols, (lay.size, lay.size))
        self._p_values = {}
        for ph in phases:
            diff, gain = ph.diff, self._gains[ph.first]
            blocks = [2.0 * (diff.T @ diff + (p.k_vel_x if axis == 0 else p.k_vel_y) * gain.T @ gain) for axis in AXES]
            values = np.concatenate([block[upper] for block in blocks] + [tail])
            self._p_values[ph.first] = values[p_perm]
        first = self.knots.block
        p_matrix = sp.csc_matrix((self._p_values[first], p_template.indices, p_template.indptr),
                                       shape=p_template.shape)
        self._p_phase = first
        self._solver = Qp(
            P=p_matrix, q=np.zeros(lay.size), A=self._with_values(np.ones(len(self._csc_perm))),
            l=-np.ones(offset), u=np.ones(offset),
            verbose=False, eps_abs=p.solver_eps, eps_rel=p.solver_eps, max_iter=p.solver_max_iter,
            # A fixed ρ: adaptive ρ refactorises the KKT matrix, a tick's most costly step,
            # every few solves; ρ = 1 took the fewest iterations on the turning-walk benchmark.
            polishing=False, warm_starting=True, adaptive_rho=False, rho=p.solver_rho, check_termination=5,
        )

    def _with_values(self, values: np.ndarray) -> sp.csc_matrix:
        t = self._a_template
        return sp.csc_matrix((values[self._csc_perm], t.indices, t.indptr), shape=t.shape)

    # -- one tick -----------------------------------------------------------------------

    def plan_support(self, window: GaitWindow, thetas: np.ndarray, v: float, omega: float) -> SupportPlan:
        p = self.p
        return plan_support(window, thetas, self.lay.m, v * p.step_duration, p.step_width, omega * p.step_duration)

    def solve(
        self,
        state: LipState,
        window: GaitWindow,
        thetas: np.ndarray,
        v: float,
        omega: float,
        heading: float,
        obstacle: HalfPlane | None = None,
    ) -> MpcSolution:
        """Plan from `state` (odometry frame) given footstep orientations `thetas` (M,),
        the reference (v, ω) and the robot's heading."""
        start = self._clock()
        plan = self.plan_support(window, thetas, v, omega)
        committed = None
        if window.committed and self._previous is not None:
            committed = self._previous.footsteps[0, :2]
        knots = self.knots.phase(window)
        q = self._linear_cost(state, plan, knots, v, omega, heading)
        # A knot on a phase boundary takes the box of the phase it begins: the box of
        # both feet that ends there contains it, so the samples before it are covered too.
        regions = plan.regions(knots.times, entering=True)
        tick = MpcTick(state, window, plan, knots, regions, obstacle, committed, relaxed=False)
        self.stats.ticks += 1
        result = self._solve_tick(tick, q)
        fallback = 0
        if result is None:
            fallback = 1
            relaxed = MpcTick(state, window, plan, knots, regions, obstacle, committed, relaxed=True)
            result = self._solve_tick(relaxed, q)
        elapsed_ms = (self._clock() - start) * 1e3
        if result is None:
            fallback = 2
            solution = self._shifted_previous(state, thetas, elapsed_ms)
        else:
            x, iters = result
            solution = self._unpack(state, knots, x, thetas, fallback, iters, elapsed_ms)
        if fallback:
            self.stats.fallbacks += 1
            self.stats.failures += fallback == 2
        self._previous = solution
        return solution

    def _linear_cost(self, state: LipState, plan: SupportPlan, knots: KnotPhase, v: float, omega: float,
                     heading: float) -> np.ndarray:
        p = self.p
        angles = heading + omega * self.sample_times
        free = self.pred.from_state[1]
        refs = v * np.column_stack([np.cos(angles), np.sin(angles)])  # (N, 2)
        # Both axes at once, as columns: w = start ⊗ z₀ (N, 2) is the current ZMP's share of ż.
        diff_start, gamma_start = self._z0_terms[knots.first]
        rest = free @ state.columns() - np.outer(gamma_start, state.zmp)
        zmp_terms = -2.0 * np.outer(diff_start, state.zmp) + 2.0 * self._gains[knots.first].T @ ((rest - refs) * self._k_vel)
        footstep_terms = -2.0 * p.footstep_regularization * plan.nominal
        return np.concatenate([zmp_terms.T.ravel(), footstep_terms.T.ravel(), np.zeros(3)])

    def _solve_tick(self, tick: MpcTick, q: np.ndarray) -> tuple[np.ndarray, int] | None:
        """One OSQP solve. The relaxed problem is always feasible, so its iterate is used
        even when the iteration limit stopped it; the hard one only if it nearly holds."""
        for fam, entries, rows in zip(self._families, self._entry_slices, self._row_slices):
            values, lower, upper = fam.fill(tick)
            self._values[entries] = values
            self._lower[rows] = lower
            self._upper[rows] = upper
        p_values = None
        if tick.knots.first != self._p_phase:
            p_values = self._p_values[tick.knots.first]
            self._p_phase = tick.knots.first
        try:
            self._solver.update(q, self._lower, self._upper, a_values=self._values[self._csc_perm], p_values=p_values)
        except QpDataError as exc:  # a NaN state, or a constraint that cannot hold: no solve, a fallback
            self.stats.data_refused += 1
            self.stats.last_data_refusal = str(exc)
            if p_values is not None:
                self._p_phase = None  # P was not updated: send it again next time
            return None
        if self._last_x is not None:
            self._solver.warm_start(x=self._shifted_primal(tick), y=self._shifted_dual(tick.knots))
        res = self._solver.solve()
        status = str(res.status)
        self.stats.statuses[status] = self.stats.statuses.get(status, 0) + 1
        if res.x is None or not np.all(np.isfinite(res.x)):
            return None
        if res.status_val not in SOLVED:
            # Out of iterations: the iterate is still usable if it nearly satisfies every
            # constraint (the ZMP box is ±10 mm; this admits a few mm).
            if res.status_val != osqp.SolverStatus.OSQP_MAX_ITER_REACHED:
                return None
            if not tick.relaxed and res.primal_residual > self.p.solver_inexact_tolerance:
                return None
            self.stats.inexact += 1
        self._last_x, self._last_y = res.x.copy(), res.y.copy()
        self._last_support = tick.window.support
        self._last_phase, self._last_z0 = tick.knots, tick.state.zmp.copy()
        return res.x, int(res.iterations)

    def _shifted_primal(self, tick: MpcTick) -> np.ndarray:
        """Last solution moved one sample on: the best guess of this tick's (warm start).
        The ZMP knots take the last plan's ZMP one sample later than their own times."""
        x, lay, last = self._last_x.copy(), self.lay, self._last_phase
        nodes = np.concatenate([[0], last.samples])
        for axis in AXES:
            z = lay.zmp(axis)
            values = np.concatenate([[self._last_z0[axis]], self._last_x[z]])
            x[z] = np.interp(tick.knots.samples + 1, nodes, values)
            f = lay.footstep(axis)
            if tick.window.support is not self._last_support:  # a footstep landed: shift them too
                x[f[:-1]] = x[f[1:]]
        return x

    def _shifted_dual(self, knots: KnotPhase) -> np.ndarray:
        """The balance rows' multipliers move one knot on when the grid has passed a knot."""
        y = self._last_y.copy()
        if knots.first == self._last_phase.first - 1:
            return y
        rows = np.arange(self._zmp_rows.start, self._zmp_rows.start + 2 * self.lay.n)  # the knots' rows
        y[rows[:-2]] = y[rows[2:]]
        return y

    def _unpack(self, state: LipState, knots: KnotPhase, x: np.ndarray, thetas: np.ndarray, fallback: int,
                iters: int, ms: float) -> MpcSolution:
        lay = self.lay
        z_knots = x[: 2 * lay.n].reshape(2, lay.n).T  # (K, 2): the layout puts x's knots first
        zmp = knots.interp @ z_knots + np.outer(knots.hold, state.zmp)
        u = knots.diff @ z_knots - np.outer(knots.start, state.zmp)
        both = self._com_from_state @ state.columns() + self._com_from_inputs @ u  # (2N, 2)
        com, com_velocity = both[: self.n], both[self.n:]
        steps = np.column_stack([x[lay.footstep(0)], x[lay.footstep(1)], thetas])
        slacks = x[[lay.stability_slack(0), lay.stability_slack(1), lay.obstacle_slack]]
        return MpcSolution(u, com, com_velocity, zmp, steps, fallback, iters, ms, slacks)

    def _shifted_previous(self, state: LipState, thetas: np.ndarray, ms: float) -> MpcSolution:
        prev = self._previous
        if prev is None:
            # Nothing to shift: hold the ZMP still, keep the footsteps where they are.
            n = self.n
            steps = np.column_stack([np.tile(state.zmp, (self.lay.m, 1)), thetas])
            zero = np.zeros((n, 2))
            return MpcSolution(zero, np.tile(state.com, (n, 1)), zero, np.tile(state.zmp, (n, 1)), steps, 2, 0, ms)
        shift = lambda a: np.vstack([a[1:], a[-1:]])  # noqa: E731 - local shorthand
        u = shift(prev.zmp_velocity)
        u[-1] = 0.0
        return MpcSolution(u, shift(prev.com), shift(prev.com_velocity), shift(prev.zmp), prev.footsteps.copy(), 2, 0, ms)


def _csc_pattern(rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]) -> tuple[sp.csc_matrix, np.ndarray]:
    """The CSC matrix of a fixed pattern given as COO entries, and the permutation that puts
    per-entry values (in COO order) into its CSC order: built with values 1..nnz."""
    nnz = len(rows)
    template = sp.coo_matrix((np.arange(1, nnz + 1, dtype=float), (rows, cols)), shape=shape).tocsc()
    if template.nnz != nnz:
        raise AssertionError("duplicate entries in the IS-MPC sparsity pattern")
    return template, template.data.astype(np.int64) - 1
