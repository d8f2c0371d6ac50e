"""The MPC's direct OSQP driver against osqp's own Python wrapper on the same problems, and the
core's positive definite solve against the general one."""

import math

import numpy as np
import osqp
import scipy.sparse as sp

from robot_agent.ismpc.qp import Qp

SETTINGS = dict(verbose=False, eps_abs=1e-6, eps_rel=1e-6, max_iter=20000, polishing=False, warm_starting=True,
                adaptive_rho=False)


def random_problem(rng, n=6, m=5):
    g = rng.normal(size=(n, n))
    p = sp.csc_matrix(np.triu(g @ g.T + np.eye(n)))
    a = sp.csc_matrix(rng.normal(size=(m, n)))
    lower, upper = -rng.uniform(0.1, 1.0, m), rng.uniform(0.1, 1.0, m)
    lower[0], upper[1] = -math.inf, math.inf  # unbounded sides, as the MPC's families give
    return p, rng.normal(size=n), a, lower, upper


def test_the_driver_solves_and_updates_as_the_wrapper_does():
    rng = np.random.default_rng(4)
    p, q, a, lower, upper = random_problem(rng)
    ours = Qp(P=p, q=q, A=a, l=lower.copy(), u=upper.copy(), **SETTINGS)
    theirs = osqp.OSQP()
    theirs.setup(P=p, q=q, A=a, l=lower.copy(), u=upper.copy(), **SETTINGS)
    for _ in range(5):
        new_q = rng.normal(size=q.shape)
        new_a = a.data * rng.uniform(0.5, 1.5, a.nnz)
        new_p = p.data * rng.uniform(0.5, 2.0)  # one scale: P stays positive definite
        l, u = lower * rng.uniform(0.5, 1.5, lower.shape), upper * rng.uniform(0.5, 1.5, upper.shape)
        ours.update(new_q, l.copy(), u.copy(), a_values=new_a, p_values=new_p)
        theirs.update(q=new_q, l=l, u=u, Ax=new_a, Px=new_p)
        mine, reference = ours.solve(), theirs.solve(raise_error=False)
        assert mine.status_val == reference.info.status_val == osqp.SolverStatus.OSQP_SOLVED
        assert mine.status == reference.info.status and mine.iterations == reference.info.iter
        np.testing.assert_allclose(mine.x, reference.x, atol=1e-12)
        np.testing.assert_allclose(mine.y, reference.y, atol=1e-12)
        assert np.all(np.isfinite(mine.x)) and mine.primal_residual < 1e-5


def test_infinite_bounds_are_clipped_in_place_to_osqps_infinity():
    rng = np.random.default_rng(5)
    p, q, a, lower, upper = random_problem(rng)
    qp = Qp(P=p, q=q, A=a, l=lower.copy(), u=upper.copy(), **SETTINGS)
    l, u = lower.copy(), upper.copy()
    qp.update(q, l, u)
    assert l[0] == -osqp.constant("OSQP_INFTY") and u[1] == osqp.constant("OSQP_INFTY")
    assert np.all(np.isfinite(qp.solve().x))


def test_solve_spd_matches_the_general_solve_and_takes_what_is_not_positive_definite():
    from robot_agent.linalg import solve_spd

    rng = np.random.default_rng(6)
    for n in (1, 3, 29):
        g = rng.normal(size=(n + 4, n))
        matrix, rhs = g.T @ g + 1e-3 * np.eye(n), rng.normal(size=n)
        np.testing.assert_allclose(solve_spd(matrix, rhs), np.linalg.solve(matrix, rhs), rtol=1e-9, atol=1e-12)
    indefinite = np.array([[1.0, 2.0], [2.0, 1.0]])  # eigenvalues 3 and -1: Cholesky fails
    np.testing.assert_allclose(indefinite @ solve_spd(indefinite, np.array([1.0, 0.0])), [1.0, 0.0], atol=1e-12)
