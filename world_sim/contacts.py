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

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from messages import nao
from messages.robot import FOOT_NAMES

# FL, FR, RL, RR walked around the quadrilateral counter-clockwise.
_HULL_ORDER = (0, 2, 3, 1)


@dataclass(frozen=True)
class _FsrSystem:
    pinv: np.ndarray  # 4x3 pseudo-inverse of the map from FSR forces to (F, F cx, F cy)
    null: np.ndarray  # unit null vector of that map: the one free direction
    quad: np.ndarray  # FSR points, counter-clockwise
    edges: np.ndarray


@lru_cache(maxsize=None)
def _fsr_system(points: tuple[tuple[float, float], ...]) -> _FsrSystem:
    p = np.asarray(points, dtype=float)
    a = np.vstack([np.ones(4), p[:, 0], p[:, 1]])
    quad = p[list(_HULL_ORDER)]
    return _FsrSystem(np.linalg.pinv(a), np.linalg.svd(a)[2][-1], quad, np.roll(quad, -1, axis=0) - quad)


def _closest_in_quad(c: np.ndarray, system: _FsrSystem) -> np.ndarray:
    quad, edges = system.quad, system.edges
    rel = c - quad
    if np.all(edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= 0):
        return c
    t = np.clip(np.einsum("ij,ij->i", rel, edges) / np.einsum("ij,ij->i", edges, edges), 0.0, 1.0)
    candidates = quad + t[:, None] * edges
    return candidates[np.argmin(np.linalg.norm(candidates - c, axis=1))]


def fsr_distribution(normal_force: float, cop, fsr_points) -> np.ndarray:
    """The four FSR forces (N) for a normal force (N) at `cop` (x, y in the sole frame);
    `fsr_points` are the four (x, y) FSR positions in the same frame and order."""
    if not normal_force > 0.0:
        return np.zeros(4)
    key = fsr_points if isinstance(fsr_points, tuple) else tuple(map(tuple, np.asarray(fsr_points).tolist()))
    system = _fsr_system(key)
    cop = _closest_in_quad(np.asarray(cop, dtype=float), system)
    forces = system.pinv @ (normal_force * np.array([1.0, cop[0], cop[1]]))
    if forces.min() < 0.0:
        null = system.null
        with np.errstate(divide="ignore", invalid="ignore"):
            bounds = -forces / null
        lower = np.max(bounds[null > 0], initial=-np.inf)
        upper = np.min(bounds[null < 0], initial=np.inf)
        forces = forces + np.clip(0.0, lower, upper) * null
    return np.maximum(forces, 0.0)  # only round-off remains negative here


@dataclass(frozen=True)
class FootPressure:
    """One sole's contact. cop_sole is (x, y) in the sole frame, cop_world the contact
    centroid in the world; with no contact both are the sole frame origin."""

    in_contact: bool
    normal_force: float
    cop_sole: np.ndarray
    cop_world: np.ndarray
    fsr: np.ndarray  # N, order front-left, front-right, rear-left, rear-right


def foot_pressure(data: mujoco.MjData, sensor_adr: int, sole_site: int, foot: str) -> FootPressure:
    reading = data.sensordata[sensor_adr : sensor_adr + 10]
    origin = data.site_xpos[sole_site].copy()
    rotation = data.site_xmat[sole_site].reshape(3, 3)
    if reading[0] <= 0:
        return FootPressure(False, 0.0, np.zeros(2), origin, np.zeros(4))
    force, centroid = reading[1:4], reading[7:10].copy()
    normal = max(float(force @ rotation[:, 2]), 0.0)
    cop = (rotation.T @ (centroid - origin))[:2]
    return FootPressure(True, normal, cop, centroid, fsr_distribution(normal, cop, nao.FSR_POSITIONS[foot]))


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
