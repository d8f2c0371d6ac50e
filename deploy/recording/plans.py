"""Each agent's plan (footsteps, support foot, MPC's ZMP and CoM preview, CoM estimate,
measured ZMP), drawn in the world.

A plan is in the agent's own odometry frame (`Plan.frame`); only the world knows where
that frame lies. The recorder anchors it once per (robot, frame): at the first plan whose
tick has a world state, it takes the transform that maps the plan's support sole onto the
world's sole of that side at that tick, and logs it as the Transform3D of
``world/robots/NAME/plan``. The anchor then stays fixed, so the agent's odometry drift
shows as the plan sliding away from the robot. Plans that come before any world state of
their robot are counted but not drawn. Constraint (9)'s forbidden half-plane is not in
`Plan`, so it is not drawn.
"""

from __future__ import annotations

import logging
from collections import OrderedDict
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING, Callable, Iterable

import numpy as np
import rerun as rr

from deploy.recording.columns import Entity, Fields, strips_array
from deploy.recording.geometry import SOLE_HALF, Planar, sole_boxes
from deploy.recording.style import Styles, rgba
from messages.angles import wrap_angle
from messages.telemetry import Plan
from messages.world import WorldState

if TYPE_CHECKING:
    from deploy.recording.columns import Sink

log = logging.getLogger("recorder")

SOLES_KEPT = 200  # ticks of world soles kept per robot to anchor a plan
ZMP_Z = 0.006
PLANNED = (90, 200, 90)
SUPPORT = (30, 120, 30)
ZMP_PLANNED = (200, 60, 200)
ZMP_MEASURED = (255, 0, 160)
COM_PREDICTED = (0, 170, 200)
FORBIDDEN = (240, 200, 0)
HALF_PLANE_EDGE_M = 0.6  # length of the drawn boundary of (9)


def half_plane_edges(half_planes: np.ndarray) -> np.ndarray:
    """The boundary lines of constraint (9) through B, drawn on the floor: [n, B] (K, 4) →
    2 points each, (2K, 3)."""
    normal, point = half_planes[:, :2], half_planes[:, 2:]
    along = np.column_stack([-normal[:, 1], normal[:, 0]]) * HALF_PLANE_EDGE_M / 2
    out = np.full((2 * len(half_planes), 3), ZMP_Z)
    out[0::2, :2] = point - along
    out[1::2, :2] = point + along
    return out


@dataclass
class _Anchor:
    frame: str
    transform: Planar  # odometry → world


class PlansView:
    def __init__(self, sink: Sink) -> None:
        self.sink = sink
        self.soles: dict[str, OrderedDict[int, tuple[np.ndarray, np.ndarray]]] = {}
        self.anchors: dict[str, _Anchor] = {}
        self.unanchored: dict[str, int] = {}
        self.styles = Styles(sink)
        self.styled: set[str] = set()
        self._expansions: dict[str, Callable[[list[Plan]], Iterable[Entity]]] = {}

    def note_world(self, state: WorldState) -> None:
        for r in state.robots:
            ticks = self.soles.setdefault(r.name, OrderedDict())
            ticks[state.tick] = (r.left_sole, r.right_sole)
            while len(ticks) > SOLES_KEPT:
                ticks.popitem(last=False)

    def anchor(self, plan: Plan) -> _Anchor | None:
        anchor = self.anchors.get(plan.robot)
        if anchor is not None and anchor.frame == plan.frame:
            return anchor
        ticks = self.soles.get(plan.robot)
        if not ticks:
            return None
        # The world state of the plan's tick, else the latest before it, else the oldest.
        tick = plan.tick if plan.tick in ticks else max((t for t in ticks if t <= plan.tick), default=next(iter(ticks)))
        left, right = ticks[tick]
        world_sole = Planar.of(left if plan.support_side == "left" else right)
        transform = world_sole.compose(Planar.of(plan.support_foot).inverse())
        anchor = _Anchor(plan.frame, transform)
        self.anchors[plan.robot] = anchor
        self.sink.log(f"world/robots/{plan.robot}/plan", rr.Transform3D(
            translation=[transform.x, transform.y, 0.0], quaternion=transform.quaternion_xyzw()))
        log.info("recorder: %s's odometry frame %r anchored at world (%.3f, %.3f, %.3f) from tick %d",
                 plan.robot, plan.frame, transform.x, transform.y, transform.theta, tick)
        return anchor

    def log(self, plan: Plan) -> bool:
        """Draw ``plan``; False when it cannot be placed in the world yet."""
        if self.anchor(plan) is None:
            self.unanchored[plan.robot] = self.unanchored.get(plan.robot, 0) + 1
            return False
        sink, base, styles = self.sink, f"world/robots/{plan.robot}/plan", self.styles
        if base not in self.styled:
            self.styled.add(base)
            for name, archetype in (
                    ("footsteps", rr.Boxes3D.from_fields(half_sizes=[SOLE_HALF], colors=[rgba(PLANNED)], radii=[0.002])),
                    ("support_foot", rr.Boxes3D.from_fields(half_sizes=[SOLE_HALF], colors=[rgba(SUPPORT)],
                                                            radii=[0.005])),
                    ("zmp_planned", rr.LineStrips3D.from_fields(radii=[0.003], colors=[rgba(ZMP_PLANNED)])),
                    ("com_predicted", rr.LineStrips3D.from_fields(radii=[0.003], colors=[rgba(COM_PREDICTED)])),
                    ("com_estimate", rr.Points3D.from_fields(radii=[0.01], colors=[rgba(COM_PREDICTED)])),
                    ("zmp_measured", rr.Points3D.from_fields(radii=[0.008], colors=[rgba(ZMP_MEASURED)]))):
                styles.once(f"{base}/{name}", lambda: archetype)
        sink.defer(f"{base}/*", plan, self._expand(plan.robot))
        return True

    def _expand(self, robot: str) -> Callable[[list[Plan]], Iterable[Entity]]:
        expand = self._expansions.get(robot)
        if expand is None:  # one object per robot: the buffer's key stays the same
            expand = self._expansions[robot] = partial(plan_rows, f"world/robots/{robot}/plan", f"plots/heading/{robot}")
        return expand


def plan_rows(base: str, plots: str, plans: list[Plan]) -> Iterable[Entity]:
    """The rows of every buffered plan at once, entity by entity (what was one rr.log per
    entity and plan): each entity has a row for every plan that has what it draws."""
    n = len(plans)
    ones = np.ones(n, dtype=int)
    # Footsteps alternate from the swing foot: +1 left, -1 right (`alternating`, for all at once).
    counts = np.array([len(p.footsteps) for p in plans])
    first = np.array([-1.0 if p.support_side == "left" else 1.0 for p in plans])
    within = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    sides = np.repeat(first, counts) * np.where(within % 2 == 0, 1.0, -1.0)
    centers, quats = sole_boxes(np.concatenate([p.footsteps for p in plans]), sides, z=0.002)
    yield f"{base}/footsteps", rr.Boxes3D, {"centers": (centers, counts), "quaternions": (quats, counts)}, None
    centers, quats = sole_boxes(np.stack([p.support_foot for p in plans]), -first, z=0.003)
    yield f"{base}/support_foot", rr.Boxes3D, {"centers": (centers, ones), "quaternions": (quats, ones)}, None
    for name, of, height in (("zmp_planned", lambda p: p.zmp_prediction, lambda p: ZMP_Z),
                             ("com_predicted", lambda p: p.com_prediction, lambda p: float(p.com_estimate[2]))):
        rows = [i for i, p in enumerate(plans) if len(of(p))]
        if rows:
            strips = [of(plans[i]) for i in rows]
            lengths = [len(strip) for strip in strips]
            points = _lifted(np.concatenate(strips), np.repeat([height(plans[i]) for i in rows], lengths))
            yield f"{base}/{name}", rr.LineStrips3D, {"strips": (strips_array(points, lengths), np.ones(len(rows), dtype=int))}, \
                np.array(rows)
    yield f"{base}/com_estimate", rr.Points3D, {"positions": (np.stack([p.com_estimate for p in plans]), ones)}, None
    rows = [i for i, p in enumerate(plans) if p.measured_zmp is not None]
    if rows:
        zmp = _lifted(np.stack([plans[i].measured_zmp for i in rows]), ZMP_Z)
        yield f"{base}/zmp_measured", rr.Points3D, {"positions": (zmp, np.ones(len(rows), dtype=int))}, np.array(rows)
    rows = [i for i, p in enumerate(plans) if p.support_region is not None]
    if rows:
        points, lengths = _closed([plans[i].support_region for i in rows])
        yield f"{base}/support_region", rr.LineStrips3D, _strip_rows(_lifted(points, ZMP_Z), lengths, SUPPORT, 0.003), \
            np.array(rows)
    rows = [i for i, p in enumerate(plans) if p.forbidden_half_plane is not None]
    if rows:
        edges = half_plane_edges(np.stack([plans[i].forbidden_half_plane for i in rows]))
        yield f"{base}/forbidden_half_plane", rr.LineStrips3D, _strip_rows(edges, [2] * len(rows), FORBIDDEN, 0.004), \
            np.array(rows)
    rows = [i for i, p in enumerate(plans) if p.forbidden_half_plane is None]
    if rows:  # what rr.Clear(recursive=False) logs
        yield f"{base}/forbidden_half_plane", rr.Clear, {"is_recursive": (np.zeros(len(rows), dtype=bool),
                                                                          np.ones(len(rows), dtype=int))}, np.array(rows)
    rows = [i for i, p in enumerate(plans) if len(p.footsteps)]
    if rows:
        turn = np.array([plans[i].footsteps[0, 2] for i in rows]) - np.array([plans[i].support_foot[2] for i in rows])
        turns = np.array([wrap_angle(t) for t in turn.tolist()])
        yield f"{plots}/next_step_turn", rr.Scalars, {"scalars": (turns, np.ones(len(rows), dtype=int))}, np.array(rows)


def _closed(rings: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Each (n, 2) ring followed by its first point (an empty one stays empty), joined, and
    the closed rings' lengths: one index gather, not a stack per ring."""
    lengths = np.array([len(r) for r in rings])
    starts = np.cumsum(lengths) - lengths
    closed = lengths + (lengths > 0)
    within = np.arange(closed.sum()) - np.repeat(np.cumsum(closed) - closed, closed)
    source = np.repeat(starts, closed) + np.where(within == np.repeat(lengths, closed), 0, within)
    return np.concatenate(rings)[source], closed


def _strip_rows(points: np.ndarray, lengths: list[int], color: tuple[int, int, int], radius: float) -> Fields:
    """One strip per row, with its colour and radius in the row (as they were logged)."""
    k = np.ones(len(lengths), dtype=int)
    return {"strips": (strips_array(points, lengths), k), "colors": (np.full(len(lengths), rgba(color), dtype=np.uint32), k),
            "radii": (np.full(len(lengths), radius), k)}


def _lifted(xy: np.ndarray, z: float | np.ndarray) -> np.ndarray:
    """Planar points (N, 2) at height ``z`` (one, or one per point), as (N, 3)."""
    out = np.empty((len(xy), 3))
    out[:, :2] = xy
    out[:, 2] = z
    return out
