"""Intrinsically stable MPC, eqs. (4)-(9): the model, the support schedule, the
constraint families, and the OSQP problem that joins them."""

from robot_agent.ismpc.constraints import HalfPlane
from robot_agent.ismpc.problem import IsMpc, MpcSolution, MpcStats

__all__ = ["HalfPlane", "IsMpc", "MpcSolution", "MpcStats"]
