"""The IS-MPC's constraint families, one small unit each, Section IV-B.

Each unit has a fixed sparsity pattern (`pattern`: local row and column of every entry)
and fills values and bounds per tick (`fill`), so the QP's structure is built once and
only numbers change while walking.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robot_agent.ismpc.blocking import KnotPhase, ZmpKnots
from robot_agent.ismpc.layout import AXES, VariableLayout
from robot_agent.ismpc.support import Regions, SupportPlan
from robot_agent.lip import LipState
from robot_agent.params import MpcParams
from robot_agent.timeline import GaitWindow

INF = math.inf


@dataclass(frozen=True)
class HalfPlane:
    """Footsteps must satisfy normal · (f − point) ≥ 0: constraint (9)."""

    normal: np.ndarray  # unit, from the obstacle towards the robot
    point: np.ndarray  # B, at distance λ from the closest obstacle point


@dataclass(frozen=True)
class MpcTick:
    """Everything that changes from one tick to the next."""

    state: LipState
    window: GaitWindow
    plan: SupportPlan
    knots: KnotPhase  # where the ZMP variables sit in the horizon
    regions: Regions  # the ZMP box at the knots
    obstacle: HalfPlane | None
    committed: np.ndarray | None  # footstep 1 pinned here (its swing is about to land)
    relaxed: bool  # fallback: (7) and (9) become weighted costs


Filled = tuple[np.ndarray, np.ndarray, np.ndarray]  # values, lower, upper


class ZmpBalance:
    """Balance (6): the ZMP stays in a box of the support foot's orientation. Beyond the
    paper, in double support too (see `SupportPlan.regions`). Imposed at the ZMP knots,
    which is at every sample between them too (see `blocking`)."""

    def __init__(self, lay: VariableLayout, params: MpcParams) -> None:
        self.lay = lay
        self.half = np.array([params.zmp_box_x, params.zmp_box_y]) / 2.0
        self.n_rows = 2 * lay.n
        rows, cols = [], []
        for i in range(lay.n):
            for r in range(2):
                entries = [lay.zmp(0)[i], lay.zmp(1)[i], *lay.footstep(0), *lay.footstep(1)]
                rows += [2 * i + r] * len(entries)
                cols += entries
        self._pattern = (np.array(rows), np.array(cols))

    def pattern(self) -> tuple[np.ndarray, np.ndarray]:
        return self._pattern

    def fill(self, tick: MpcTick) -> Filled:
        reg, m = tick.regions, self.lay.m
        c, s = np.cos(reg.theta), np.sin(reg.theta)
        # Per knot and row (the box's two axes): coefficients of z_x, z_y, then −those
        # times each footstep's share in the box centre, for f_x and f_y.
        values = np.empty((self.lay.n, 2, 2 + 2 * m))
        values[:, 0, 0], values[:, 0, 1], values[:, 1, 0], values[:, 1, 1] = c, s, -s, c
        values[:, :, 2: 2 + m] = -values[:, :, 0, None] * reg.coef[:, None, :]
        values[:, :, 2 + m:] = -values[:, :, 1, None] * reg.coef[:, None, :]
        offset = (values[:, :, 0] * reg.const[:, None, 0] + values[:, :, 1] * reg.const[:, None, 1]).ravel()
        half = (self.half + reg.widen).ravel()
        return values.ravel(), offset - half, offset + half


class Stability:
    """The stability constraint (7): the divergent component x_u = c + ċ/η matches the
    discounted future ZMP motion, which keeps the CoM bounded whatever the horizon:
    Σ k_i ż_i (+ the tail) = x_u − z_0, written in the ZMP knots (see `blocking`).

    Tails: `truncated` (ZMP at rest after the horizon), `periodic` (the horizon's inputs
    repeat; the paper's printed form), `anticipative` (after the horizon the ZMP follows
    the centre of the footsteps previewed beyond it), `none` (the constraint removed: the
    CoM is then free to diverge)."""

    def __init__(self, lay: VariableLayout, params: MpcParams, knots: ZmpKnots) -> None:
        self.lay, self.tail = lay, params.tail
        eta, delta, n = params.eta, params.delta, params.n_samples
        self.eta, self.horizon = eta, n * delta
        i = np.arange(1, n + 1)
        k = (np.exp(-eta * (i - 1) * delta) - np.exp(-eta * i * delta)) / eta
        if self.tail == "periodic":
            k = k / (1.0 - math.exp(-eta * n * delta))
        # ż = diff · z_knots − start · z_0, so Σ k_i ż_i = (k · diff) z_knots − (k · start) z_0:
        # per grid phase, the knots' coefficients and the current ZMP's.
        self._phases = {ph.first: (k @ ph.diff, float(k @ ph.start)) for ph in knots.phases()}
        self.discount = math.exp(-eta * self.horizon)
        self.n_rows = 2
        rows, cols = [], []
        for axis in AXES:
            entries = [*lay.zmp(axis), *lay.footstep(axis), lay.stability_slack(axis)]
            rows += [axis] * len(entries)
            cols += entries
        self._pattern = (np.array(rows), np.array(cols))

    def pattern(self) -> tuple[np.ndarray, np.ndarray]:
        return self._pattern

    def fill(self, tick: MpcTick) -> Filled:
        n, m = self.lay.n, self.lay.m
        values = np.zeros((2, n + m + 1))
        on_knots, on_z0 = self._phases[tick.knots.first]
        values[:, :n] = on_knots
        if self.tail == "anticipative":
            values[:, n - 1] -= self.discount  # the jump from z_N (the last knot) to the previewed centre
        values[:, -1] = 1.0
        z0 = tick.state.zmp
        rhs = tick.state.divergent_component(self.eta) - z0 + on_z0 * z0
        if self.tail == "anticipative":
            centre = tick.plan.regions(np.array([self.horizon]))
            motion_coef, motion_const = tick.plan.tail_integral(self.horizon, self.eta)
            values[:, n: n + m] = self.discount * centre.coef[0] + motion_coef
            rhs = rhs - self.discount * centre.const[0] - motion_const
        if self.tail == "none":
            return values.ravel(), np.full(2, -INF), np.full(2, INF)
        return values.ravel(), rhs, rhs


class KinematicFeasibility:
    """Kinematic feasibility (8): each footstep lies in a box of the previous footstep's
    frame, ±L to the side (the sign alternates with the foot)."""

    def __init__(self, lay: VariableLayout, params: MpcParams) -> None:
        self.lay = lay
        box = np.array([params.footstep_box_x, params.footstep_box_y])
        self.half = box / 2.0 if params.footstep_box_halved else box
        self.width = params.step_width
        self.n_rows = 2 * lay.m
        rows, cols = [], []
        for j in range(lay.m):
            for r in range(2):
                entries = [lay.footstep(0)[j], lay.footstep(1)[j]]
                if j > 0:
                    entries += [lay.footstep(0)[j - 1], lay.footstep(1)[j - 1]]
                rows += [2 * j + r] * len(entries)
                cols += entries
        self._pattern = (np.array(rows), np.array(cols))

    def pattern(self) -> tuple[np.ndarray, np.ndarray]:
        return self._pattern

    def fill(self, tick: MpcTick) -> Filled:
        # Scalar maths: M is two or three, where numpy's per-call cost would dominate.
        values, bounds = [], []
        support = tick.window.support
        hx, hy = float(self.half[0]), float(self.half[1])
        for j in range(self.lay.m):
            theta_prev = float(tick.plan.theta[j + 1])  # footstep j's predecessor (table row j + 1)
            c, s = math.cos(theta_prev), math.sin(theta_prev)
            lateral = self.width if tick.window.sides[j] == "left" else -self.width
            if j == 0:  # relative to the support foot, a constant
                values += [c, s, -s, c]
                along, across = c * support.x + s * support.y, -s * support.x + c * support.y
            else:
                values += [c, s, -c, -s, -s, c, s, -c]
                along = across = 0.0
            bounds += [along - hx, along + hx, across + lateral - hy, across + lateral + hy]
        limits = np.array(bounds).reshape(-1, 2)
        return np.array(values), limits[:, 0], limits[:, 1]


class ObstacleAvoidance:
    """The obstacle constraint (9): no footstep beyond the line through B normal to the
    direction of the closest obstacle point."""

    def __init__(self, lay: VariableLayout) -> None:
        self.lay = lay
        self.n_rows = lay.m
        rows, cols = [], []
        for j in range(lay.m):
            rows += [j, j, j]
            cols += [lay.footstep(0)[j], lay.footstep(1)[j], lay.obstacle_slack]
        self._pattern = (np.array(rows), np.array(cols))
        self._zeros, self._free, self._upper = np.zeros(3 * lay.m), np.full(lay.m, -INF), np.full(lay.m, INF)

    def pattern(self) -> tuple[np.ndarray, np.ndarray]:
        return self._pattern

    def fill(self, tick: MpcTick) -> Filled:
        m = self.lay.m
        if tick.obstacle is None:
            return self._zeros, self._free, self._upper
        n, b = tick.obstacle.normal, tick.obstacle.point
        return np.tile([n[0], n[1], 1.0], m), np.full(m, float(n @ b)), self._upper


class Pins:
    """Bounds on single variables: a committed footstep (its swing is about to land),
    footsteps that will not land at all (standing, or past the final footstep: pinned to
    their nominal place, so nothing in the problem is left undetermined), and the slacks
    (zero unless the tick falls back to the relaxed problem)."""

    def __init__(self, lay: VariableLayout) -> None:
        self.lay = lay
        cols = [*lay.footstep(0), *lay.footstep(1), lay.stability_slack(0), lay.stability_slack(1), lay.obstacle_slack]
        self.n_rows = len(cols)
        self._pattern = (np.arange(self.n_rows), np.array(cols))

    def pattern(self) -> tuple[np.ndarray, np.ndarray]:
        return self._pattern

    def fill(self, tick: MpcTick) -> Filled:
        m = self.lay.m
        lower = np.concatenate([np.full(2 * m, -INF), [0.0, 0.0, 0.0]])
        upper = np.concatenate([np.full(2 * m, INF), [0.0, 0.0, 0.0]])
        for j in range(m):
            if not math.isfinite(tick.window.landing[j]):
                lower[[j, m + j]] = upper[[j, m + j]] = tick.plan.nominal[j]
        if tick.committed is not None:
            lower[[0, m]] = upper[[0, m]] = tick.committed
        if tick.relaxed:
            lower[2 * m: 2 * m + 2], upper[2 * m:] = -INF, INF
        return np.ones(self.n_rows), lower, upper
