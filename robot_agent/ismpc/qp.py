"""OSQP called the way a 100 Hz loop needs it: set up once, then per tick new values,
a warm start and a solve.

osqp's Python wrapper, on every update and solve, looks its infinity constant up twice,
keeps copies of the data for its derivative feature and builds a namespace of twenty-odd
info fields: that bookkeeping cost as much as the solve itself. So the problem is set up
through the public API and then driven through the extension's solver
object that the wrapper holds. That object is not part of osqp's documented API, hence
the pin on osqp 1.1 and the check at construction, which fails loudly if it changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp

_EXTENSION_API = ("update_data_vec", "update_data_mat", "warm_start", "solve", "info", "solution")


class QpDataError(ValueError):
    """Data that are not a problem (a NaN, a lower bound above its upper bound): refused
    before OSQP sees them, which would otherwise print an error, keep its previous data and
    let the next solve answer the last tick's problem."""


@dataclass(frozen=True)
class QpResult:
    x: np.ndarray | None  # primal; the solver's own buffer until the next solve
    y: np.ndarray | None  # dual
    status_val: int
    status: str
    iterations: int
    primal_residual: float


class Qp:
    def __init__(self, **setup: object) -> None:
        """`osqp.OSQP().setup(**setup)`: P, q, A, l, u and the settings."""
        wrapper = osqp.OSQP()
        wrapper.setup(**setup)
        solver = getattr(wrapper, "_solver", None)
        missing = [name for name in _EXTENSION_API if not hasattr(solver, name)]
        if missing:
            raise RuntimeError(f"osqp {osqp.__version__}: its solver object lacks {missing}; "
                               "robot_agent.ismpc.qp was written for osqp 1.1")
        self._wrapper = wrapper  # owns the solver object
        self._solver = solver
        self._infinity = float(osqp.constant("OSQP_INFTY"))

    def update(self, q: np.ndarray, lower: np.ndarray, upper: np.ndarray,
               a_values: np.ndarray | None = None, p_values: np.ndarray | None = None) -> None:
        """New linear cost and bounds (clipped in place to OSQP's infinity, as the wrapper
        would) and, if given, new values of A and of P's upper triangle in their CSC
        order. One call: OSQP refactorises once per call that changes a matrix.

        Raises `QpDataError`, the solver's data untouched, for a NaN anywhere or a lower
        bound above its upper bound; or if OSQP refuses the data all the same."""
        for name, values in (("q", q), ("l", lower), ("u", upper), ("A", a_values), ("P", p_values)):
            if values is not None and np.isnan(values).any():
                raise QpDataError(f"{name}[{int(np.flatnonzero(np.isnan(values))[0])}] is NaN")
        crossed = np.flatnonzero(lower > upper)
        if len(crossed):
            row = int(crossed[0])
            raise QpDataError(f"row {row}: lower bound {lower[row]:.6g} above upper bound {upper[row]:.6g}")
        np.maximum(lower, -self._infinity, out=lower)
        np.minimum(upper, self._infinity, out=upper)
        code = self._solver.update_data_vec(q=q, l=lower, u=upper)
        if code == 0 and (a_values is not None or p_values is not None):
            code = self._solver.update_data_mat(P_x=p_values, P_i=None, A_x=a_values, A_i=None)
        if code != 0:
            raise QpDataError(f"OSQP refused the data (exit code {code})")

    def warm_start(self, x: np.ndarray, y: np.ndarray) -> None:
        self._solver.warm_start(x, y)

    def solve(self) -> QpResult:
        self._solver.solve()
        info, solution = self._solver.info, self._solver.solution
        return QpResult(solution.x, solution.y, info.status_val, info.status, info.iter, info.prim_res)
