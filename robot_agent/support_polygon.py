"""Where the ZMP may be: the support foot's sole in single support, the convex hull of
both soles in double support. Used to judge a plan or a measurement, not by the MPC
(which keeps its ZMP inside a smaller box, (6))."""

from __future__ import annotations

import math

import numpy as np

from messages.nao import sole_rectangle
from robot_agent.timeline import GaitWindow


def sole_corners(x: float, y: float, yaw: float, rect: tuple[float, float, float, float]) -> np.ndarray:
    """(4, 2) corners of a sole rectangle (x_min, x_max, y_min, y_max) in its own frame,
    placed at (x, y, yaw)."""
    x0, x1, y0, y1 = rect
    local = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    c, s = math.cos(yaw), math.sin(yaw)
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise hull (monotone chain)."""
    pts = sorted(map(tuple, np.asarray(points, dtype=float)))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def distance_outside(point: np.ndarray, polygon: np.ndarray) -> float:
    """Distance from `point` to a counter-clockwise convex polygon; 0 inside."""
    p = np.asarray(point, dtype=float)
    n = len(polygon)
    inside = True
    best = math.inf
    for i in range(n):
        a, b = polygon[i], polygon[(i + 1) % n]
        edge = b - a
        if edge[0] * (p[1] - a[1]) - edge[1] * (p[0] - a[0]) < 0:
            inside = False
        t = min(max(float(np.dot(p - a, edge) / max(np.dot(edge, edge), 1e-18)), 0.0), 1.0)
        best = min(best, float(np.linalg.norm(p - (a + t * edge))))
    return 0.0 if inside else best


def support_region(window: GaitWindow, footstep_ahead_of_sole: float = 0.0) -> np.ndarray:
    """The support polygon of a tick: the support sole in single support, the hull of both
    soles in double support. Footsteps are points `footstep_ahead_of_sole` metres ahead of
    the sole frame (below the ankle) along the foot: 0 for the LIP walker, the sole's
    centre for the MuJoCo walking controller."""

    def corners(step) -> np.ndarray:
        x0, x1, y0, y1 = sole_rectangle(step.side)
        rect = (x0 - footstep_ahead_of_sole, x1 - footstep_ahead_of_sole, y0, y1)
        return sole_corners(step.x, step.y, step.theta, rect)

    if window.single_support:
        return convex_hull(corners(window.support))
    return convex_hull(np.vstack([corners(window.support), corners(window.previous)]))
