"""Where each decision variable of the IS-MPC lives in the QP's variable vector.

The paper's decision variables are N ZMP velocities and M footstep positions per axis.
We solve for ZMP *positions* instead, at the K knots of `blocking` (K = N without
blocking: an invertible change of variables, ż_i = (z_i − z_{i−1})/δ with z_0 the current
ZMP): the ZMP constraints (6) then touch one variable each instead of a growing prefix of
inputs, which keeps OSQP's KKT matrix — which it must refactorise every tick, since the
constraint values change — small and sparse.
Predicted CoM states are not variables; they are linear in the inputs (`lip.Prediction`):
with them as variables tied by model equalities, ADMM needed thousands of iterations. Three slack
variables let the stability constraint (7) and the obstacle constraint (9) turn into
heavily weighted costs when a tick's QP is infeasible; they are pinned to zero otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

AXES = (0, 1)  # x, y of the odometry frame


@dataclass(frozen=True)
class VariableLayout:
    n: int  # ZMP knots K (N when the ZMP is not blocked)
    m: int  # footsteps M

    def zmp(self, axis: int) -> np.ndarray:
        """ZMP positions at knots 1..K."""
        return axis * self.n + np.arange(self.n)

    def footstep(self, axis: int) -> np.ndarray:
        """Positions of footsteps 1..M."""
        return 2 * self.n + axis * self.m + np.arange(self.m)

    def stability_slack(self, axis: int) -> int:
        return 2 * self.n + 2 * self.m + axis

    @property
    def obstacle_slack(self) -> int:
        return 2 * self.n + 2 * self.m + 2

    @property
    def size(self) -> int:
        return 2 * self.n + 2 * self.m + 3
