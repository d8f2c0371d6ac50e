"""Footstep orientations: the quadratic program (3), Section IV-A.

Minimise over θ1..θM

    Σj ((θj − θj−1)/Ts − ω)² + kobs · w(θobs)/d² · (θj − θavo)²
    subject to |θj − θj−1| ≤ θmax,

with θ0 the orientation of the current support foot. θavo = θobs ∓ π/2 is the tangent at
the closest obstacle point that turns away from the obstacle: an obstacle on the left
(θobs > 0) gives θobs − π/2. ω, w and d are held at their current values over the horizon,
as in the paper.

The weight w(θobs) is 1 within ±`weight_flat_half_angle` of the direction the robot walks
(its front for the pursuer, its back for the evader, who walks backwards), falls off as a
raised cosine, and is 0 from ±`weight_zero_half_angle` (π/2: the edge of the half-plane)
on. The paper's Fig. 5 shows this shape only roughly; the raised cosine makes it smooth,
so an obstacle drifting across the edge of the half-plane changes the plan continuously.

Angles are in the robot's odometry frame and are not wrapped: θavo is placed within π of
the robot's heading so the cost never asks for a turn the long way round.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from messages.angles import wrap_angle
from robot_agent.linalg import solve_spd
from robot_agent.params import FootstepParams
from robot_agent.velocity import Role


@dataclass(frozen=True)
class ObstacleSighting:
    """The closest obstacle point (A3), in the robot's own frame."""

    distance: float  # m, d
    bearing: float  # rad, θobs, from the sagittal axis


def obstacle_weight(bearing: float, role: Role, params: FootstepParams) -> float:
    """w(θobs): pursuers heed obstacles ahead, evaders those behind."""
    angle = abs(wrap_angle(bearing if role == "pursuer" else bearing - math.pi))
    flat, zero = params.weight_flat_half_angle, params.weight_zero_half_angle
    if angle <= flat:
        return 1.0
    if angle >= zero:
        return 0.0
    return 0.5 * (1.0 + math.cos(math.pi * (angle - flat) / (zero - flat)))


def avoidance_direction(bearing: float) -> float:
    """θavo relative to the sagittal axis: the tangent turning away from the obstacle."""
    sign = 1.0 if wrap_angle(bearing) >= 0.0 else -1.0
    return wrap_angle(bearing) - sign * math.pi / 2.0


class FootstepOrientationQP:
    """Solves (3) exactly for M orientations.

    In the step variables d_j = θj − θj−1 the constraint is a box, |d_j| ≤ θmax, so the
    problem is a strictly convex box-constrained QP in M (2 or 3) variables. Its optimum
    is found exactly by trying every active set (3^M of them) — cheaper and more precise
    at this size than an iterative solver, whose tolerance showed up as wrong turns."""

    def __init__(self, n_footsteps: int, step_duration: float, params: FootstepParams) -> None:
        if not 1 <= n_footsteps <= 6:
            raise ValueError("n_footsteps: must be between 1 and 6")
        params.validate()
        self.params = params
        self.m = n_footsteps
        self.ts = step_duration
        # θ = θ0·1 + S d with S lower-triangular ones (cumulative sum).
        self._s = np.tril(np.ones((n_footsteps, n_footsteps)))
        self._sts = self._s.T @ self._s
        self._active_sets = list(itertools.product((-1, 0, 1), repeat=n_footsteps))

    def solve(
        self,
        theta0: float,
        omega: float,
        heading: float,
        role: Role,
        obstacle: ObstacleSighting | None,
    ) -> np.ndarray:
        """θ1..θM in the odometry frame. `heading` is the robot's sagittal axis there."""
        p = self.params
        gain = 0.0
        theta_avo = heading
        if obstacle is not None:
            w = obstacle_weight(obstacle.bearing, role, p)
            d = max(obstacle.distance, p.min_obstacle_distance)
            gain = p.k_obs * w / d**2
            theta_avo = heading + avoidance_direction(obstacle.bearing)
        # Place θavo within π of θ0 so the obstacle term never asks for a turn the long way.
        theta_avo = theta0 + wrap_angle(theta_avo - theta0)
        # Cost ½ dᵀ H d + gᵀ d: Σ (d_j/Ts − ω)² + gain Σ (θ0 + (S d)_j − θavo)².
        m, ts = self.m, self.ts
        hessian = 2.0 * (np.eye(m) / ts**2 + gain * self._sts)
        linear = -2.0 * omega / ts * np.ones(m) + 2.0 * gain * (theta0 - theta_avo) * self._s.T @ np.ones(m)
        steps = self._box_qp(hessian, linear, p.theta_max)
        return theta0 + np.cumsum(steps)

    def _box_qp(self, hessian: np.ndarray, linear: np.ndarray, bound: float) -> np.ndarray:
        unconstrained = solve_spd(hessian, -linear)
        if np.all(np.abs(unconstrained) <= bound):
            return unconstrained
        best, best_cost = None, math.inf
        for active in self._active_sets:
            fixed = np.array(active, dtype=float) * bound
            free = np.array([a == 0 for a in active])
            d = fixed.copy()
            if free.any():
                rhs = -(linear[free] + hessian[np.ix_(free, ~free)] @ fixed[~free])
                d[free] = solve_spd(hessian[np.ix_(free, free)], rhs)
                if np.any(np.abs(d[free]) > bound + 1e-12):
                    continue
            cost = 0.5 * d @ hessian @ d + linear @ d
            if cost < best_cost:
                best, best_cost = d, cost
        return np.clip(best, -bound, bound)
