"""Small dense solves of the control core.

Every system solved per tick here is symmetric positive definite (normal equations with
damping, the footstep orientation QP's Hessian, and their principal submatrices), so a
Cholesky solve through LAPACK's dposv does it at a third of `numpy.linalg.solve`'s cost,
which for these 3- to 29-unknown systems is mostly call overhead.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack


def solve_spd(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x with matrix @ x = rhs, for a symmetric positive definite matrix. One that is not
    (numerically) goes to the general LU solve, which raises if it is singular."""
    if len(rhs) == 0:  # an active set that pins every variable
        return np.zeros(0)
    _, x, info = lapack.dposv(matrix, rhs)
    if info != 0:
        return np.linalg.solve(matrix, rhs)
    return x
