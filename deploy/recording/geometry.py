"""Small geometry for drawing: quaternions (wire order [w, x, y, z]), planar frames, and
the NAO's link shapes, read once from the MJCF both the world and the agents load."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from messages import nao

# MuJoCo's geom type codes.
_SPHERE, _CAPSULE, _CYLINDER, _BOX = 2, 3, 5, 6


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products of (..., 4) arrays in [w, x, y, z] order."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate (..., 3) vectors by (..., 4) unit quaternions [w, x, y, z]."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.cross checks and moves axes on every call, which on small arrays costs many times
    # the arithmetic written out here.
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


@dataclass(frozen=True)
class Planar:
    """A planar rigid transform [x, y, theta]: maps a frame's coordinates into its parent's."""

    x: float
    y: float
    theta: float

    @staticmethod
    def of(pose: np.ndarray) -> Planar:
        return Planar(float(pose[0]), float(pose[1]), float(pose[2]))

    def compose(self, other: Planar) -> Planar:
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Planar(self.x + c * other.x - s * other.y, self.y + s * other.x + c * other.y, self.theta + other.theta)

    def inverse(self) -> Planar:
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Planar(-(c * self.x + s * self.y), s * self.x - c * self.y, -self.theta)

    def quaternion_xyzw(self) -> list[float]:
        return [0.0, 0.0, math.sin(self.theta / 2), math.cos(self.theta / 2)]


SOLE_HALF = ((nao.SOLE_FRONT + nao.SOLE_BACK) / 2, (nao.SOLE_INNER + nao.SOLE_OUTER) / 2, 0.002)


def alternating(first_side: str, n: int) -> np.ndarray:
    """+1 (left) / -1 (right) for n footsteps in stepping order starting with ``first_side``."""
    sign = 1.0 if first_side == "left" else -1.0
    return sign * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)


def sole_boxes(poses: np.ndarray, sides: np.ndarray, z: float = 0.002) -> tuple[np.ndarray, np.ndarray]:
    """Centres (M, 3) and xyzw quaternions (M, 4) of NAO soles at planar poses (M, 3) of
    the sole frames; ``sides`` +1 left, -1 right (a sole's box is off its frame's origin:
    forward, and towards the outer edge)."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    n = len(poses)
    dx = (nao.SOLE_FRONT - nao.SOLE_BACK) / 2
    dy = np.asarray(sides, dtype=float) * (nao.SOLE_OUTER - nao.SOLE_INNER) / 2
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    centers = np.column_stack([poses[:, 0] + c * dx - s * dy, poses[:, 1] + s * dx + c * dy, np.full(n, z)])
    quats = np.column_stack([np.zeros(n), np.zeros(n), np.sin(poses[:, 2] / 2), np.cos(poses[:, 2] / 2)])
    return centers, quats


@lru_cache(maxsize=8)
def _unit_circle(n: int) -> np.ndarray:
    """(n + 1, 3): cos, sin, 0 around the full turn (the ring closes on itself)."""
    a = np.linspace(0.0, 2 * math.pi, n + 1)
    unit = np.column_stack([np.cos(a), np.sin(a), np.zeros(n + 1)])
    unit.flags.writeable = False  # shared by every call
    return unit


def circle(cx: float, cy: float, radius: float, z: float = 0.003, n: int = 64) -> np.ndarray:
    # Scaled and moved from a cached ring: the trigonometry once, not per drawing.
    return _unit_circle(n) * (radius, radius, 0.0) + (cx, cy, z)


def wedge(x: float, y: float, heading: float, field_of_view: float, radius: float,
          z: float = 0.004, n: int = 32) -> np.ndarray:
    """The outline of a field of view: a sector, or a circle when it is the full turn."""
    if field_of_view >= 2 * math.pi - 1e-9:
        return circle(x, y, radius, z, 2 * n)
    a = heading + np.linspace(-field_of_view / 2, field_of_view / 2, n + 1)
    arc = np.column_stack([x + radius * np.cos(a), y + radius * np.sin(a), np.full(n + 1, z)])
    apex = np.array([[x, y, z]])
    return np.vstack([apex, arc, apex])


@dataclass(frozen=True)
class LinkShapes:
    """The NAO's geoms grouped by shape, each with the index of its link in
    ``EpisodeInfo.link_names`` and its pose in that link's frame."""

    kind: str  # "box", "capsule", "cylinder", "sphere"
    link_rows: np.ndarray  # (G,) int
    positions: np.ndarray  # (G, 3) in the link frame
    quaternions: np.ndarray  # (G, 4) wxyz, in the link frame
    sizes: np.ndarray  # box: half sizes (G, 3); capsule/cylinder: [radius, half length]; sphere: [radius]

    def place(self, link_poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions (..., G, 3) and orientations (..., G, 4 wxyz) of these geoms
        from link poses (..., L, 7): one tick, or many stacked (..., the ticks)."""
        links = link_poses[..., self.link_rows, :]
        q = quat_mul(links[..., 3:], self.quaternions)
        return links[..., :3] + quat_rotate(links[..., 3:], self.positions), q


@dataclass(frozen=True)
class AllShapes:
    """Every group of `LinkShapes` at once: one placement per robot and tick, then slices."""

    groups: tuple[tuple[LinkShapes, slice], ...]
    together: LinkShapes | None

    @staticmethod
    def of(shapes: tuple[LinkShapes, ...]) -> AllShapes:
        if not shapes:
            return AllShapes((), None)
        groups, start = [], 0
        for shape in shapes:
            groups.append((shape, slice(start, start + len(shape.link_rows))))
            start += len(shape.link_rows)
        together = LinkShapes("all", np.concatenate([s.link_rows for s in shapes]),
                              np.concatenate([s.positions for s in shapes]),
                              np.concatenate([s.quaternions for s in shapes]), np.zeros((start, 1)))
        return AllShapes(tuple(groups), together)

    def place(self, link_poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World centres, wxyz and xyzw orientations of every geom, in group order."""
        centers, quats = self.together.place(link_poses)
        return centers, quats, wxyz_to_xyzw(quats)


@lru_cache(maxsize=8)
def nao_link_shapes(link_names: tuple[str, ...]) -> tuple[LinkShapes, ...]:
    """The NAO's geoms for links named like ``link_names`` (geoms of other bodies are left
    out); empty when the model cannot be loaded."""
    try:
        import mujoco
        model = mujoco.MjModel.from_xml_path(str(nao.MODEL_PATH))
    except Exception:  # noqa: BLE001 - drawing links is optional; bases are drawn anyway
        return ()
    rows = {name: i for i, name in enumerate(link_names)}
    groups: dict[str, list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]] = {}
    names = {_BOX: "box", _CAPSULE: "capsule", _CYLINDER: "cylinder", _SPHERE: "sphere"}
    for g in range(model.ngeom):
        kind = names.get(int(model.geom_type[g]))
        body = model.body(int(model.geom_bodyid[g])).name
        if kind is None or body not in rows:
            continue
        groups.setdefault(kind, []).append(
            (rows[body], model.geom_pos[g].copy(), model.geom_quat[g].copy(), model.geom_size[g].copy()))
    shapes = []
    for kind, items in groups.items():
        shapes.append(LinkShapes(kind, np.array([i[0] for i in items], dtype=int), np.array([i[1] for i in items]),
                                 np.array([i[2] for i in items]), np.array([i[3] for i in items])))
    return tuple(shapes)
