"""Where each decision variable of the IS-MPC lives in the QP's variable vector.

The decision variables are the paper's: N ZMP velocities and M footstep positions per
axis. Predicted states are not variables; they are linear in the inputs (`lip.Prediction`),
which keeps the problem small and OSQP's ADMM well conditioned (with states as variables
tied by 6N model equalities, ADMM needed thousands of iterations here). Three slack
variables let the stability constraint (7) and the obstacle constraint (9) turn into
heavily weighted costs when a tick's QP is infeasible; they are pinned to zero otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

AXES = (0, 1)  # x, y of the odometry frame


@dataclass(frozen=True)
class VariableLayout:
    n: int  # samples N
    m: int  # footsteps M

    def u(self, axis: int) -> np.ndarray:
        """ZMP velocities of samples 1..N."""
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
