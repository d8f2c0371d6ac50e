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
import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import rerun as rr

from deploy.recording.geometry import SOLE_HALF, Planar, alternating, sole_boxes
from deploy.recording.style import Styles, rgba
from messages.telemetry import Plan
from messages.world import WorldState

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


def half_plane_edge(half_plane: np.ndarray) -> np.ndarray:
    """The boundary line of constraint (9) through B, drawn on the floor: [n, B] → 2 points."""
    normal, point = half_plane[:2], half_plane[2:]
    along = np.array([-normal[1], normal[0]]) * HALF_PLANE_EDGE_M / 2
    return np.array([[*(point - along), ZMP_Z], [*(point + along), ZMP_Z]])


@dataclass
class _Anchor:
    frame: str
    transform: Planar  # odometry → world


class PlansView:
    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self.soles: dict[str, OrderedDict[int, tuple[np.ndarray, np.ndarray]]] = {}
        self.anchors: dict[str, _Anchor] = {}
        self.unanchored: dict[str, int] = {}
        self.styles = Styles(rec)
        self.styled: set[str] = set()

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
        self.rec.log(f"world/robots/{plan.robot}/plan", rr.Transform3D(
            translation=[transform.x, transform.y, 0.0], quaternion=transform.quaternion_xyzw()))
        log.info("recorder: %s's odometry frame %r anchored at world (%.3f, %.3f, %.3f) from tick %d",
                 plan.robot, plan.frame, transform.x, transform.y, transform.theta, tick)
        return anchor

    def log(self, plan: Plan) -> bool:
        """Draw ``plan``; False when it cannot be placed in the world yet."""
        if self.anchor(plan) is None:
            self.unanchored[plan.robot] = self.unanchored.get(plan.robot, 0) + 1
            return False
        rec, base, styles = self.rec, f"world/robots/{plan.robot}/plan", self.styles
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
        swing = "right" if plan.support_side == "left" else "left"
        centers, quats = sole_boxes(plan.footsteps, alternating(swing, len(plan.footsteps)), z=0.002)
        rec.log(f"{base}/footsteps", rr.Boxes3D.from_fields(centers=centers, quaternions=quats))
        centers, quats = sole_boxes(plan.support_foot[None, :], alternating(plan.support_side, 1), z=0.003)
        rec.log(f"{base}/support_foot", rr.Boxes3D.from_fields(centers=centers, quaternions=quats))
        com_z = float(plan.com_estimate[2])
        if len(plan.zmp_prediction):
            rec.log(f"{base}/zmp_planned", rr.LineStrips3D.from_fields(
                strips=[np.column_stack([plan.zmp_prediction, np.full(len(plan.zmp_prediction), ZMP_Z)])]))
        if len(plan.com_prediction):
            rec.log(f"{base}/com_predicted", rr.LineStrips3D.from_fields(
                strips=[np.column_stack([plan.com_prediction, np.full(len(plan.com_prediction), com_z)])]))
        rec.log(f"{base}/com_estimate", rr.Points3D.from_fields(positions=[plan.com_estimate]))
        if plan.measured_zmp is not None:
            rec.log(f"{base}/zmp_measured", rr.Points3D.from_fields(positions=[[*plan.measured_zmp, ZMP_Z]]))
        if plan.support_region is not None:
            ring = np.vstack([plan.support_region, plan.support_region[:1]])
            rec.log(f"{base}/support_region", rr.LineStrips3D(
                [np.column_stack([ring, np.full(len(ring), ZMP_Z)])], colors=[rgba(SUPPORT)], radii=[0.003]))
        if plan.forbidden_half_plane is not None:
            rec.log(f"{base}/forbidden_half_plane", rr.LineStrips3D(
                [half_plane_edge(plan.forbidden_half_plane)], colors=[rgba(FORBIDDEN)], radii=[0.004]))
        else:
            rec.log(f"{base}/forbidden_half_plane", rr.Clear(recursive=False))
        if len(plan.footsteps):
            turn = math.remainder(float(plan.footsteps[0, 2] - plan.support_foot[2]), 2 * math.pi)
            rec.log(f"plots/heading/{plan.robot}/next_step_turn", rr.Scalars([turn]))
        return True
