"""Gait generation, the middle of Fig. 2: footstep orientations (3) → IS-MPC (4)-(9) →
swing-foot trajectory, advanced by the gait timeline. Pure: arrays in, arrays out.

The same object runs in the LIP walker, in the MuJoCo harness, in the agent process and
on a NAO; whoever drives it supplies the LIP state (in the robot's odometry frame), the
velocity command of (1)-(2) and the closest obstacle as sensed (A3).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from robot_agent.footsteps import FootstepOrientationQP, ObstacleSighting
from robot_agent.ismpc import HalfPlane, IsMpc, MpcSolution
from robot_agent.lip import LipState
from robot_agent.params import ControllerParams
from robot_agent.swing import SwingSample, swing_sample
from robot_agent.timeline import Footstep, GaitTimeline, GaitWindow
from robot_agent.velocity import Role, VelocityCommand


@dataclass(frozen=True)
class GaitOutput:
    solution: MpcSolution
    window: GaitWindow  # the schedule the MPC planned with
    support: Footstep  # support foot during this tick
    swing: SwingSample  # the other foot's reference (at rest in double support)
    touchdown: Footstep | None  # the footstep that landed at the end of this tick
    obstacle: HalfPlane | None  # the half-plane of (9) used, if any
    footstep_ms: float
    mpc_ms: float
    tick_ms: float


class GaitGenerator:
    """One robot's gait generation. Holds the timeline, the two QPs and the swing state."""

    def __init__(self, params: ControllerParams, role: Role, left: Footstep, right: Footstep) -> None:
        self.params = params
        self.role = role
        mp = params.mpc
        self.timeline = GaitTimeline(mp, left, right)
        self.footstep_qp = FootstepOrientationQP(mp.n_footsteps, mp.step_duration, params.footsteps)
        self.mpc = IsMpc(mp)
        self.swing: SwingSample = swing_sample(right.xy, right.theta, right.xy, right.theta, 0.0, 1.0, 0.0)
        self._last: MpcSolution | None = None

    @property
    def stats(self):
        return self.mpc.stats

    def heading(self) -> float:
        """The robot's sagittal direction in the odometry frame: halfway between its feet."""
        return 0.5 * (self.timeline.support.theta + self.swing.yaw)

    def obstacle_half_plane(self, com: np.ndarray, heading: float, sighting: ObstacleSighting) -> HalfPlane:
        """(9): B lies on the line from the CoM to the closest obstacle point, λ from it."""
        direction = heading + sighting.bearing
        towards = np.array([math.cos(direction), math.sin(direction)])
        closest = com + sighting.distance * towards
        normal = -towards
        return HalfPlane(normal, closest + self.params.mpc.obstacle_safety * normal)

    def tick(self, state: LipState, command: VelocityCommand, obstacle: ObstacleSighting | None) -> GaitOutput:
        start = time.perf_counter()
        walk = abs(command.v) > 1e-9 or abs(command.omega) > 1e-9
        self.timeline.request(walk, first_swing="left" if command.omega >= 0.0 else "right")
        mp = self.params.mpc
        window = self.timeline.window(mp.n_footsteps + (mp.preview_steps if mp.tail == "anticipative" else 0))
        heading = self.heading()
        support = window.support
        thetas = self.footstep_qp.solve(support.theta, command.omega, heading, self.role, obstacle,
                                         command.heading_error)
        if window.committed and self._last is not None:
            thetas[0] = self._last.footsteps[0, 2]  # the landing foot's yaw is frozen with its position
        qp_done = time.perf_counter()
        half_plane = None if obstacle is None else self.obstacle_half_plane(state.com, heading, obstacle)
        solution = self.mpc.solve(state, window, thetas, command.v, command.omega, heading, half_plane)
        self.swing = self._swing(window, solution)
        self._last = solution
        nxt = solution.footsteps[0]
        touchdown = self.timeline.advance(Footstep(float(nxt[0]), float(nxt[1]), float(nxt[2]), window.sides[0]))
        end = time.perf_counter()
        return GaitOutput(
            solution, window, support, self.swing, touchdown, half_plane,
            footstep_ms=(qp_done - start) * 1e3, mpc_ms=solution.solve_ms, tick_ms=(end - start) * 1e3,
        )

    def _swing(self, window: GaitWindow, solution: MpcSolution) -> SwingSample:
        return self.swing_ahead(window, solution, 0)[0]

    def swing_ahead(self, window: GaitWindow, solution: MpcSolution, lead: int) -> tuple[SwingSample, float | None]:
        """The swing foot's reference at the end of the tick that begins ``lead`` ticks from
        now (a body that applies commands that many ticks late executes this tick's command
        then), and its progress through the single support there; the progress is None when
        the foot is on the floor over that tick (double support, standing, or landed
        already), and the sample is then the foot at rest where it stands or landed. With
        ``lead`` = 0 this is the tick's own swing, at the end of the tick: the reference
        leads the foot by one tick, as the servos trail their targets by about that much.

        Times are counted in whole ticks (the window's times are sums of ticks, and a
        rounding error must not move a phase by one): a double support `lead` ticks or
        fewer before its lift-off already swings, a single support as close to its end
        has landed."""
        mp = self.params.mpc
        duration = mp.single_support
        lift = window.previous
        if window.single_support:
            swung = window.swing_progress * duration  # s of the swing done at the start of this tick
        else:
            segments = window.segments
            swings_next = len(segments) > 1 and math.isfinite(segments[1].end)  # not standing, not the last step
            swung = -segments[0].end if swings_next else -math.inf  # the lift-off is this far ahead
        begins = round(swung / mp.delta + lead) * mp.delta if math.isfinite(swung) else swung
        if not 0.0 <= begins < duration - 1e-9:
            if begins < 0.0:
                xy, yaw = lift.xy, lift.theta
            else:
                landed = solution.footsteps[0]
                xy, yaw = np.asarray(landed[:2], dtype=float), float(landed[2])
            return swing_sample(xy, yaw, xy, yaw, 0.0, 1.0, 0.0), None
        target = solution.footsteps[0]
        progress = (begins + mp.delta) / duration
        return swing_sample(lift.xy, lift.theta, target[:2], float(target[2]), progress, duration,
                            self.params.swing.height), progress
