"""One weighted, damped least-squares problem over every task, under box bounds:

    u = argmin  sum_k |W_k^1/2 (J_k u - (ff_k - K e_k))|^2 + damping |u|^2,  lower <= u <= upper

Weights, not strict priorities: a single solve of a 29-unknown system is cheap and smooth,
and with the support foot weighted far above the rest it behaves as the near-hard
constraint it is. The bounds are handled by a small active set on the normal equations:
variables that would leave their box are pinned at the bound and the rest re-solved;
a pinned variable is released again when the cost would rather move it back inside.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from robot_agent.kinematics.configuration import Configuration
from robot_agent.kinematics.task import Task
from robot_agent.linalg import solve_spd


def stack(tasks: Sequence[Task], configuration: Configuration, gain: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(J, target rate, row weights) of all tasks, one row per task row."""
    jacobians, rates, weights = [], [], []
    for task in tasks:
        error, jacobian, feedforward = task.terms(configuration)
        jacobians.append(jacobian)
        rates.append(feedforward - gain * error)
        weights.append(task.row_weights())
    return np.vstack(jacobians), np.concatenate(rates), np.concatenate(weights)


def solve_box_least_squares(
    jacobian: np.ndarray, rate: np.ndarray, weights: np.ndarray, damping: float,
    lower: np.ndarray, upper: np.ndarray, max_iterations: int = 20,
) -> np.ndarray:
    weighted = jacobian * weights[:, None]
    hessian = jacobian.T @ weighted
    hessian.flat[:: hessian.shape[0] + 1] += damping  # the diagonal, in place
    gradient = weighted.T @ rate
    u = solve_spd(hessian, gradient)
    pinned = (u < lower) | (u > upper)
    if not pinned.any():
        return u
    u = np.clip(u, lower, upper)
    for _ in range(max_iterations):
        free = ~pinned
        rhs = gradient[free] - hessian[np.ix_(free, pinned)] @ u[pinned]
        u[free] = solve_spd(hessian[np.ix_(free, free)], rhs)
        out = free & ((u < lower) | (u > upper))
        if out.any():
            u[out] = np.clip(u[out], lower[out], upper[out])
            pinned |= out
            continue
        # KKT: at an upper bound the cost must still want u larger (gradient of the cost
        # <= 0), at a lower bound smaller; release the worst offender and re-solve.
        cost_gradient = hessian @ u - gradient
        at_upper = pinned & (u >= upper)
        wrong = np.where(at_upper, cost_gradient, -cost_gradient)
        wrong[~pinned | (lower >= upper)] = 0.0
        worst = int(np.argmax(wrong))
        if wrong[worst] <= 1e-12:
            break
        pinned[worst] = False
    return np.clip(u, lower, upper)
