"""Foot force sensing: net normal force and centre of pressure per sole, and the four
FSR readings a NAO would report for them.

Each sole's MJCF contact sensor (reduce="netforce", sole as geom2) gives the net force
on the sole in world axes and the force-weighted centroid of its contacts, which on flat
ground is the CoP. Whatever touches the sole counts (floor, obstacle, the other foot,
another robot), as it would press on real FSRs. Like any MuJoCo sensor it describes the
state at the start of the last `mj_step`, the same state `site_xpos` holds afterwards.

FSR distribution: four forces f at the FSR points p_i must sum to the normal force F and
put their centroid at the CoP c: sum f_i = F, sum f_i p_i = F c (three equations, four
unknowns). We report the minimum-norm solution. Real FSRs cannot pull, so when it has a
negative entry we move along the one-dimensional solution set to the nearest
non-negative point; when the CoP lies outside the FSRs' quadrilateral no non-negative
solution exists and we use the nearest point of the quadrilateral as the CoP instead.
Forces are in newtons (LoLA reports kilograms: divide by g at the bridge).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from messages import nao
from messages.robot import FOOT_NAMES

# FL, FR, RL, RR walked around the quadrilateral counter-clockwise.
_HULL_ORDER = (0, 2, 3, 1)
# How a walk is judged from the contacts: a CoP closer than COP_MARGIN to its sole's edge
# means the foot is tipping; a sole pressing the floor harder than TOUCH_FORCE touches it.
COP_MARGIN = 0.002  # m
TOUCH_FORCE = 0.5  # N


@dataclass(frozen=True)
class _FsrSystem:
    """The FSR geometry of one sole, as plain floats: this runs for every foot of every
    robot at every tick, and on 3- and 4-element vectors numpy's per-call overhead costs
    more than the arithmetic."""

    pinv: tuple[tuple[float, float, float], ...]  # 4x3 pseudo-inverse of the map from FSR forces to (F, F cx, F cy)
    null: tuple[float, ...]  # unit null vector of that map: the one free direction
    quad: tuple[tuple[float, float], ...]  # FSR points, counter-clockwise
    edges: tuple[tuple[float, float], ...]
    edge_sq: tuple[float, ...]  # squared edge lengths


@lru_cache(maxsize=None)
def _fsr_system(points: tuple[tuple[float, float], ...]) -> _FsrSystem:
    p = np.asarray(points, dtype=float)
    a = np.vstack([np.ones(4), p[:, 0], p[:, 1]])
    quad = p[list(_HULL_ORDER)]
    edges = np.roll(quad, -1, axis=0) - quad
    return _FsrSystem(
        tuple(map(tuple, np.linalg.pinv(a).tolist())), tuple(np.linalg.svd(a)[2][-1].tolist()),
        tuple(map(tuple, quad.tolist())), tuple(map(tuple, edges.tolist())),
        tuple(np.einsum("ij,ij->i", edges, edges).tolist()))


def _closest_in_quad(cx: float, cy: float, system: _FsrSystem) -> tuple[float, float]:
    """The point of the FSR quadrilateral nearest to (cx, cy): itself when inside, else the
    nearest point of the nearest edge (the first such edge on a tie)."""
    quad, edges = system.quad, system.edges
    for (qx, qy), (ex, ey) in zip(quad, edges):
        if not ex * (cy - qy) - ey * (cx - qx) >= 0:
            break
    else:
        return cx, cy
    best = math.inf
    nearest = (cx, cy)
    for (qx, qy), (ex, ey), length_sq in zip(quad, edges, system.edge_sq):
        t = min(max(((cx - qx) * ex + (cy - qy) * ey) / length_sq, 0.0), 1.0)
        px, py = qx + t * ex, qy + t * ey
        distance = math.hypot(px - cx, py - cy)
        if distance < best:
            best, nearest = distance, (px, py)
    return nearest


def _fsr_forces(normal_force: float, cx: float, cy: float, system: _FsrSystem) -> list[float]:
    """`fsr_distribution` as a list, for callers that build their own arrays."""
    if not normal_force > 0.0:
        return [0.0, 0.0, 0.0, 0.0]
    cx, cy = _closest_in_quad(cx, cy, system)
    forces = [a0 * normal_force + a1 * (normal_force * cx) + a2 * (normal_force * cy) for a0, a1, a2 in system.pinv]
    if min(forces) < 0.0:
        # Along the null vector each force bounds the step from one side; entries with a
        # zero null component bound nothing.
        lower, upper = -math.inf, math.inf
        for f, n in zip(forces, system.null):
            if n > 0.0:
                lower = max(lower, -f / n)
            elif n < 0.0:
                upper = min(upper, -f / n)
        step = min(max(0.0, lower), upper)
        forces = [f + step * n for f, n in zip(forces, system.null)]
    return [f if f > 0.0 else 0.0 for f in forces]  # only round-off remains negative here


def fsr_distribution(normal_force: float, cop, fsr_points) -> np.ndarray:
    """The four FSR forces (N) for a normal force (N) at `cop` (x, y in the sole frame);
    `fsr_points` are the four (x, y) FSR positions in the same frame and order."""
    if not normal_force > 0.0:
        return np.zeros(4)
    key = fsr_points if isinstance(fsr_points, tuple) else tuple(map(tuple, np.asarray(fsr_points).tolist()))
    cx, cy = float(cop[0]), float(cop[1])
    return np.array(_fsr_forces(float(normal_force), cx, cy, _fsr_system(key)))


@dataclass(frozen=True)
class FootPressure:
    """One sole's contact. cop_sole is (x, y) in the sole frame, cop_world the contact
    centroid in the world; with no contact both are the sole frame origin."""

    in_contact: bool
    normal_force: float
    cop_sole: np.ndarray
    cop_world: np.ndarray
    fsr: np.ndarray  # N, order front-left, front-right, rear-left, rear-right


def sole_reading(reading: list[float], origin: list[float], rotation: list[float],
                 system: _FsrSystem) -> tuple[float, float, float, list[float]] | None:
    """Normal force, CoP (x, y in the sole frame) and FSR forces of one sole from plain
    floats: its contact sensor's ten values, the sole site's position and its row-major
    rotation matrix; None without contact."""
    if reading[0] <= 0:
        return None
    _, fx, fy, fz, _, _, _, px, py, pz = reading
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation
    normal = max(fx * r02 + fy * r12 + fz * r22, 0.0)
    dx, dy, dz = px - origin[0], py - origin[1], pz - origin[2]
    cx = r00 * dx + r10 * dy + r20 * dz
    cy = r01 * dx + r11 * dy + r21 * dz
    return normal, cx, cy, _fsr_forces(normal, cx, cy, system)


def foot_system(foot: str) -> _FsrSystem:
    """The FSR geometry of a NAO's `foot`, for `sole_reading`."""
    return _fsr_system(nao.FSR_POSITIONS[foot])


def foot_pressure(data: mujoco.MjData, sensor_adr: int, sole_site: int, foot: str) -> FootPressure:
    reading = data.sensordata[sensor_adr : sensor_adr + 10].tolist()
    origin = data.site_xpos[sole_site].copy()
    sole = sole_reading(reading, origin.tolist(), data.site_xmat[sole_site].tolist(), foot_system(foot))
    if sole is None:
        return FootPressure(False, 0.0, np.zeros(2), origin, np.zeros(4))
    normal, cx, cy, forces = sole
    return FootPressure(True, normal, np.array([cx, cy]), np.array(reading[7:10]), np.array(forces))


def sole_margin(cop_sole: np.ndarray, foot: str) -> float:
    """How far a CoP (x, y in the sole frame of ``foot``) lies inside that sole's rectangle,
    m: the distance to the nearest edge, < 0 outside."""
    x_min, x_max, y_min, y_max = nao.sole_rectangle(foot)
    x, y = float(cop_sole[0]), float(cop_sole[1])
    return min(x - x_min, x_max - x, y - y_min, y_max - y)


def foot_pressures(data: mujoco.MjData, handles) -> dict[str, FootPressure]:
    """Both feet of the robot `handles` (a `world_sim.scene.RobotHandles`), by foot name."""
    return {
        foot: foot_pressure(data, handles.foot_contact_adr[i], handles.sole_sites[i], foot)
        for i, foot in enumerate(FOOT_NAMES)
    }


def fsr_values(data: mujoco.MjData, handles) -> np.ndarray:
    """The eight FSR forces (N) in `messages.robot.FSR_NAMES` order."""
    pressures = foot_pressures(data, handles)
    return np.concatenate([pressures[foot].fsr for foot in FOOT_NAMES])
