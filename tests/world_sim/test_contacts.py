"""The FSR distribution against a plain numpy statement of the sum in the contacts module's
docstring: minimum-norm forces, moved along the null vector when one is negative, with a
CoP outside the FSR quadrilateral replaced by its nearest point of it."""

import numpy as np
import pytest

from messages import nao
from world_sim.contacts import fsr_distribution


def reference(normal_force, cop, points):
    """The forces, and whether they needed the move along the null vector."""
    if not normal_force > 0.0:
        return np.zeros(4), False
    p = np.asarray(points, dtype=float)
    a = np.vstack([np.ones(4), p.T])
    quad = p[[0, 2, 3, 1]]  # counter-clockwise
    edges = np.roll(quad, -1, axis=0) - quad
    c = np.asarray(cop, dtype=float)
    rel = c - quad
    if not np.all(edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= 0):
        t = np.clip(np.sum(rel * edges, axis=1) / np.sum(edges * edges, axis=1), 0.0, 1.0)
        candidates = quad + t[:, None] * edges
        c = candidates[np.argmin(np.linalg.norm(candidates - c, axis=1))]
    forces = np.linalg.pinv(a) @ (normal_force * np.array([1.0, *c]))
    null = np.linalg.svd(a)[2][-1]
    moved = forces.min() < 0
    if moved:
        steps = -forces / null
        step = np.clip(0.0, steps[null > 0].max(initial=-np.inf), steps[null < 0].min(initial=np.inf))
        forces = forces + step * null
    return np.maximum(forces, 0.0), moved


@pytest.mark.parametrize("foot", sorted(nao.FSR_POSITIONS))
def test_fsr_distribution_matches_the_numpy_statement(foot):
    points = nao.FSR_POSITIONS[foot]
    rng = np.random.default_rng(11)
    corners = np.asarray(points)
    cases = [(rng.uniform(0.0, 400.0), rng.dirichlet(np.ones(4)) @ corners) for _ in range(150)]  # inside
    cases += [(rng.uniform(0.0, 400.0), rng.uniform([-0.12, -0.08], [0.15, 0.08])) for _ in range(150)]  # mostly outside
    cases += [(0.0, np.zeros(2)), (-3.0, np.array([0.01, 0.0])), (-0.0, np.array([0.5, 0.5]))]
    cases += [(25.0, corner) for corner in corners]  # on the boundary
    outside = moved = 0
    for force, cop in cases:
        expected, needed_move = reference(force, cop, points)
        moved += needed_move
        np.testing.assert_allclose(fsr_distribution(force, cop, points), expected, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fsr_distribution(force, tuple(cop), corners), expected, rtol=0, atol=1e-12)
        outside += not np.allclose(expected @ corners, force * cop) and force > 0
    assert outside > 100 and moved > 20  # both the projection and the null-space move ran
