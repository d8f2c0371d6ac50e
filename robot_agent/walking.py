"""The walking controller: one robot's whole pipeline from proprioception to joint targets,
one control tick at a time (Fig. 2 from the velocity command down). Pure: no simulator, no
network; the same object runs in the in-process MuJoCo harness, in the agent process and
on a NAO.

    reading ─► estimator ─► (DCM correction of the MPC state) ─► gait generator
            ─► swing sample, CoM sample ─► kinematic controller
            ─► + servo sag compensation + gyro damping ─► joint targets

Frames. The gait generator plans in the *gait frame*: the footsteps it placed are, by
definition, where the feet are. The estimator keeps its own odometry frame, anchored at the
support sole as it measured it at each landing. The two share the support foot, so every
estimate is carried into the gait frame through it: relative to the support sole (as the
estimator sees it) is relative to the support footstep (as the gait placed it). The
kinematic controller works in the gait frame, its support sole laid on the support footstep.

Closing the loop: "proprioceptive feedback is used for both MPC and kinematic control".

MPC. Its state is its own prediction for this tick (sample 1 of its last plan), corrected
towards the measurement through the divergent component of motion (DCM, ξ = c + ċ/η) only,
and only by what lies beyond a deadband:

    e   = ξ_measured − ξ_predicted
    b  += (δ / τ_bias) (e − b)                slow bias: what the robot always does differently
    Δ   = the part of e − b outside the deadband ellipse, clipped
    ξ  += gain · Δ   (c and ċ each take half; the ZMP stays the plan's)

and the corrected state is what the MPC plans from and predicts from next (an observer with
a dead zone). Why not the measured state, and why the dead zone: the body is position
controlled. Its CoM follows the commanded one, lagging by a servo tick and sagging by the
load; the kinematic model misses the real mass distribution; and the estimator's CoM
velocity (a LIP filter driven by the FSR ZMP) swings ±10 mm in ξ at step frequency because a
walking NAO's ZMP is not the LIP's (the swing leg alone moves it 2-5 cm). Re-initialising
the MPC from the measurement hands these errors to the plan, the plan moves the commanded
CoM by them, the servos trail the new command by the same again, and the plan integrates
them into a drift (a per-tick gain of 0.1 without a dead zone fell within 3 s of walking). A stiff position-controlled body also
rejects moderate pushes by itself, its servos pulling it back onto the plan; moving the
plan with the push takes that restoring force away (with a 4 × 2.5 cm dead zone, gains of
0.1-0.3 turned survived 15 N pushes into falls). So the dead zone is the ankle's own
capacity: the ZMP may leave the MPC's ±1 cm box by about 6 cm along the sole and 3.5 cm
across it before the foot tips, and only a DCM error beyond that needs the plan (new
footsteps through the stability constraint (7)). The bias filter keeps persistent offsets
(model errors) out.

What it measurably does in MuJoCo: nothing in normal walking (no acceptance walk leaves the
dead zone); of the pushes the robustness tests apply (0.1 s, 10 N sideways, 15 N fore-aft)
only the forward one reaches it, for 6 ticks, without a measurable effect; over a scan of
15-30 N pushes it moved the plan in the larger ones and changed the outcome once, for the
worse (25 N to the left: survived open loop, fell with the correction). It is kept, low and
dead-banded, because the loop through the MPC is the paper's (above); `gain = 0`
(`walking.correction.gain`) is the MPC open loop and loses nothing measured.

Kinematic control. Two proprioceptive loops that do make the walk more robust:
- servo sag compensation (`robot_agent.compliance`): the targets are raised by τ/kp for the
  torques the planned load needs, the load shared between the feet as the FSRs measure it;
- gyro damping: the ankle roll and pitch targets of the feet on the floor move with the
  torso's roll and pitch rates, so the servos resist the whole body rotating about a sole
  edge (after a push a stiff body rocks heel to toe and edge to edge for seconds without it),
  and with the torso's roll away from the commanded one (`walking.tilt_feedback`), which
  ends the lateral rocking a side push leaves behind.

A body that applies its commands late (`walking.actuation_delay` ticks: 1 on LoLA, whose
actuator packet is in force from the next cycle on) executes this tick's command that much
later, so the references are read that far along the plan: the CoM and its velocity at
sample `lead` of the MPC's solution, the swing foot at the end of that later tick
(`GaitGenerator.swing_ahead`: it lifts off and lands that much earlier in the command, and
the foot counts as in the air, for the damping, the torso's yaw rate and the clearance,
when it is in the air then), and the sag compensation's ZMP and acceleration at that sample.
The MPC itself still plans from this tick's state.

Every setting named here is in the controller's parameter set: `ControllerParams.walking`
(`robot_agent.params.walking`, the ``[walking]`` tables of a parameter file).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from messages.robot import JOINT_NAMES
from robot_agent.compliance import ComplianceCompensation
from robot_agent.estimator import EstimatedState, ProprioceptiveEstimator, ProprioceptiveReading
from robot_agent.footsteps import ObstacleSighting
from robot_agent.gait import GaitGenerator, GaitOutput
from robot_agent.kinematics import FlatPose, JointTargets, KinematicController, KinematicTargets
from robot_agent.kinematics.configuration import Configuration
from robot_agent.kinematics.frames import roll_pitch_of
from robot_agent.lip import LipState
from robot_agent.params import ControllerParams
from robot_agent.robot_model import RobotModel, load_robot_model
from robot_agent.timeline import Footstep
from robot_agent.velocity import Role, VelocityCommand


@dataclass(frozen=True, eq=False)
class WalkingOutput:
    """One tick of the controller: the joint targets, and what the agent publishes. Positions
    are in the gait frame unless named otherwise."""

    joints: JointTargets
    gait: GaitOutput  # the plan: MPC solution, footsteps, support, swing, touchdown
    estimate: EstimatedState  # the estimator's state, in its own odometry frame
    com: np.ndarray  # (3,) estimated CoM, gait frame
    com_velocity: np.ndarray  # (3,)
    zmp: np.ndarray | None  # (3,) measured ZMP (FSRs), gait frame; None without load
    mpc_state: LipState  # what the MPC planned from this tick
    dcm_error: np.ndarray  # (2,) measured minus predicted DCM, before bias removal
    dcm_bias: np.ndarray  # (2,)
    dcm_shift: np.ndarray  # (2,) what the correction added to the MPC state's DCM this tick
    estimator_ms: float
    gait_ms: float  # footstep QP + MPC + swing
    kinematics_ms: float  # the kinematic controller's step
    compensation_ms: float  # servo sag compensation and gyro damping
    tick_ms: float  # the whole controller tick


class _PlanarMap:
    """The rigid map of the floor that takes one flat pose onto another (heights unchanged):
    estimator frame to gait frame, on floats (it maps three vectors a tick)."""

    def __init__(self, source: FlatPose, target: FlatPose) -> None:
        turn = target.yaw - source.yaw
        self._c, self._s = math.cos(turn), math.sin(turn)
        self._source, self._target = (source.x, source.y), (target.x, target.y)

    def vector(self, v: np.ndarray) -> np.ndarray:
        x, y, z = float(v[0]), float(v[1]), float(v[2])
        return np.array([self._c * x - self._s * y, self._s * x + self._c * y, z])

    def point(self, p: np.ndarray) -> np.ndarray:
        turned = self.vector(np.array([p[0] - self._source[0], p[1] - self._source[1], p[2]]))
        turned[0] += self._target[0]
        turned[1] += self._target[1]
        return turned


class WalkingController:
    """One robot's controller, every setting from one parameter set: the gait's (`velocity`,
    `footsteps`, `mpc`, `swing`) and its own (`walking`, also `settings` here)."""

    def __init__(self, params: ControllerParams | None = None, role: Role = "pursuer",
                 robot: RobotModel | None = None) -> None:
        self.params = params if params is not None else ControllerParams()
        self.role = role
        self.settings = self.params.walking
        self.robot = robot if robot is not None else load_robot_model()
        # Both step once per control tick: their time step is the MPC's δ.
        self.estimator = ProprioceptiveEstimator(self.robot, self.settings.estimator, self.params.mpc.delta)
        self.kinematics = KinematicController(self.robot, self.settings.kinematics, self.params.mpc.delta)
        self.compliance = ComplianceCompensation(self.robot)
        self._ankles = {foot: (JOINT_NAMES.index(prefix + "AnkleRoll"), JOINT_NAMES.index(prefix + "AnklePitch"))
                        for foot, prefix in (("left", "L"), ("right", "R"))}
        self._foot_force: np.ndarray | None = None
        self._tilt_bias: np.ndarray | None = None  # slow part of the torso's tilt error (roll, pitch)
        self.gait: GaitGenerator | None = None
        self._prediction: LipState | None = None
        self._bias = np.zeros(2)
        self._start_offset = np.zeros(3)
        self._last_walk: VelocityCommand | None = None
        self.ticks = 0

    # -- start ---------------------------------------------------------------------------

    def reset(self, reading: ProprioceptiveReading) -> JointTargets:
        """Start standing where the robot stands: the gait frame has its origin midway between
        the soles, x along their mean heading. Returns the first joint targets."""
        joints = reading.joint_position
        standing = Configuration.standing(self.robot, joints, "left", FlatPose(0.0, 0.0, 0.0))
        steps = {foot: self._step_of(FlatPose.projected(standing.sole_pose(foot))) for foot in ("left", "right")}
        yaw = 0.5 * (steps["left"].yaw + steps["right"].yaw)
        mid = 0.5 * (np.array([steps["left"].x, steps["left"].y]) + np.array([steps["right"].x, steps["right"].y]))
        c, s = math.cos(yaw), math.sin(yaw)

        def placed(p: FlatPose) -> FlatPose:
            d = np.array([p.x, p.y]) - mid
            return FlatPose(c * d[0] + s * d[1], -s * d[0] + c * d[1], p.yaw - yaw)

        left, right = placed(steps["left"]), placed(steps["right"])
        self.gait = GaitGenerator(self.params, self.role,
                                  Footstep(left.x, left.y, left.yaw, "left"), Footstep(right.x, right.y, right.yaw, "right"))
        support = self.gait.timeline.support
        pose = self._sole_of(left if support.side == "left" else right)
        state = self.estimator.reset(reading, support.side, pose)
        # The MPC starts at rest with its CoM midway between the feet, where the ZMP has the
        # most room; the kinematic CoM reference moves there from the measured CoM over
        # `settings.height_ramp` (the measured CoM of a NAO standing is ~1 cm ahead of its
        # ankles, at the edge of the ZMP box).
        self._prediction = LipState.at_rest(np.zeros(2))
        self._start_offset = state.com - np.array([0.0, 0.0, self.params.mpc.com_height])
        self._bias = np.zeros(2)
        self._last_walk = None
        self.ticks = 0
        self._foot_force = reading.foot_force.copy()
        self._tilt_bias = None
        return self.kinematics.reset(joints, support.side, pose)

    # -- one tick ------------------------------------------------------------------------

    def step(self, reading: ProprioceptiveReading, command: VelocityCommand,
             obstacle: ObstacleSighting | None = None) -> WalkingOutput:
        if self.gait is None or self._prediction is None:
            raise RuntimeError("WalkingController.reset must be called before step")
        start = time.perf_counter()
        gait = self.gait
        support = gait.timeline.support
        estimate = self.estimator.update(reading, support=support.side)
        to_gait = _PlanarMap(estimate.support_pose, self._sole_of(support))
        com = to_gait.point(estimate.com)
        com_velocity = to_gait.vector(estimate.com_velocity)
        zmp = None if estimate.zmp is None else to_gait.point(estimate.zmp)
        estimated = time.perf_counter()

        state, error, shift = self._corrected_state(com[:2], com_velocity[:2])
        command = self._gated(command)
        out = gait.tick(state, command, obstacle)
        planned = time.perf_counter()

        solution, window = out.solution, out.window
        # The references of the tick in which the body will apply this command (see
        # `walking.actuation_delay`): `lead` ticks further along the plan.
        lead = self.settings.actuation_delay
        swing, progress = gait.swing_ahead(window, solution, lead)
        in_air = progress is not None
        offset = self._start_offset * (1.0 - self._ramp())
        sole_velocity = self._sole_velocity(swing)
        targets = KinematicTargets(
            support=window.support.side,
            support_pose=self._sole_of(window.support),
            com_position=np.array([*solution.com[lead], self.params.mpc.com_height]) + offset,
            com_velocity=np.array([*solution.com_velocity[lead], 0.0]),
            swing_position=self._swing_position(progress, swing, sole_velocity),
            swing_velocity=sole_velocity,
            swing_yaw=swing.yaw,
            swing_yaw_rate=swing.yaw_rate,
            torso_yaw=gait.heading(),
            torso_yaw_rate=0.5 * swing.yaw_rate if in_air else 0.0,
            double_support=not in_air,
        )
        commanded = self.kinematics.step(targets)
        kinematic = time.perf_counter()
        joints = self._joint_targets(commanded, reading, solution, window.support.side, in_air, lead)
        done = time.perf_counter()

        # The MPC's prediction for the next tick: sample 1 of the plan it just made.
        self._prediction = LipState(solution.com[0].copy(), solution.com_velocity[0].copy(), solution.zmp[0].copy())
        self.ticks += 1
        return WalkingOutput(
            joints=joints, gait=out, estimate=estimate, com=com, com_velocity=com_velocity, zmp=zmp,
            mpc_state=state, dcm_error=error, dcm_bias=self._bias.copy(), dcm_shift=shift,
            estimator_ms=(estimated - start) * 1e3, gait_ms=(planned - estimated) * 1e3,
            kinematics_ms=(kinematic - planned) * 1e3, compensation_ms=(done - kinematic) * 1e3,
            tick_ms=(done - start) * 1e3,
        )

    def _gated(self, command: VelocityCommand) -> VelocityCommand:
        """A stop asked for while a foot swings waits for it to land. The timeline makes the
        footstep in flight the final one (beside the other foot), so a stop mid-swing would
        turn the swing round and replan the whole support at once: in MuJoCo the support
        foot then rolled onto its edges. Deferred to the touchdown, the stop makes
        the next footstep final, before it lifts."""
        walking = abs(command.v) > 1e-9 or abs(command.omega) > 1e-9
        timeline = self.gait.timeline
        if walking or timeline.state != "walking" or self._last_walk is None:
            if walking:
                self._last_walk = command
            return command
        if timeline.window(self.params.mpc.n_footsteps).single_support:
            return self._last_walk
        return command

    def _damping(self, reading: ProprioceptiveReading, support: str, in_air: bool) -> np.ndarray | None:
        """Gyro damping at the ankles of the feet on the floor (``in_air``: the swing foot is
        off it when the command acts): the targets move with the torso's roll and pitch
        rates so that the servos resist the whole body rotating about a sole edge, and with
        `tilt_feedback`, with its tilt away from the commanded torso's (less its slow part,
        `tilt_bias_time_constant`). None when off or without the sensors."""
        gains, tilt_gains = self.settings.gyro_feedback, self.settings.tilt_feedback
        rate = reading.gyroscope is not None and any(gains)
        tilt = reading.torso_angles is not None and any(tilt_gains)
        if not (rate or tilt):
            return None
        roll_term = pitch_term = 0.0
        if rate:
            roll_term += gains[0] * float(reading.gyroscope[0])
            pitch_term += gains[1] * float(reading.gyroscope[1])
        if tilt:
            commanded = np.array(roll_pitch_of(self.kinematics.torso_pose().rotation))
            error = np.asarray(reading.torso_angles[:2], dtype=float) - commanded
            if self._tilt_bias is None:
                self._tilt_bias = error.copy()
            self._tilt_bias += self.params.mpc.delta / self.settings.tilt_bias_time_constant * (error - self._tilt_bias)
            error = error - self._tilt_bias
            roll_term += tilt_gains[0] * float(error[0])
            pitch_term += tilt_gains[1] * float(error[1])
        offsets = np.zeros(len(JOINT_NAMES))
        for foot in ([support] if in_air else ["left", "right"]):
            roll, pitch = self._ankles[foot]
            offsets[roll] = roll_term
            offsets[pitch] = pitch_term
        return offsets

    def _compensation(self, reading: ProprioceptiveReading, solution, lead: int) -> np.ndarray | None:
        """The sag the planned load causes when the command acts, ``lead`` ticks along the
        plan (what to raise the kinematic controller's angles by), the load shared between
        the feet as the FSRs measure it. None when off."""
        scale = self.settings.compliance
        if scale <= 0.0:
            return None
        blend = self.params.mpc.delta / (self.settings.compliance_time_constant + self.params.mpc.delta)
        self._foot_force += blend * (reading.foot_force - self._foot_force)
        left, total = float(self._foot_force[:4].sum()), float(self._foot_force.sum())
        share = left / total if total > 1e-6 else 0.5
        eta2 = self.params.mpc.eta ** 2
        acceleration = eta2 * (solution.com[lead] - solution.zmp[lead])
        return scale * self.compliance.offsets(self.kinematics.configuration, solution.zmp[lead], acceleration, share)

    def _joint_targets(self, commanded: JointTargets, reading: ProprioceptiveReading, solution, support: str,
                       in_air: bool, lead: int) -> JointTargets:
        """The kinematic controller's angles, compensated and damped, within the joint ranges."""
        position = commanded.position
        for offsets in (self._compensation(reading, solution, lead), self._damping(reading, support, in_air)):
            if offsets is not None:
                position = position + offsets
        return JointTargets(self.kinematics.limits.clip(position), commanded.velocity)

    def _corrected_state(self, com: np.ndarray, com_velocity: np.ndarray) -> tuple[LipState, np.ndarray, np.ndarray]:
        """The MPC's prediction for now, its DCM moved a little towards the measured one."""
        correction, mp = self.settings.correction, self.params.mpc
        eta = mp.eta
        predicted = self._prediction
        error = (com + com_velocity / eta) - predicted.divergent_component(eta)
        if self.ticks == 0:
            self._bias = error.copy()
        self._bias += mp.delta / correction.bias_time_constant * (error - self._bias)
        beyond = self._beyond_deadband(error - self._bias)
        if beyond is None or correction.gain == 0.0:
            return LipState(predicted.com.copy(), predicted.com_velocity.copy(), predicted.zmp.copy()), error, np.zeros(2)
        delta = np.clip(beyond, -correction.max_correction, correction.max_correction)
        shift = correction.gain * delta  # of ξ; the stable component c − ċ/η stays
        state = LipState(predicted.com + 0.5 * shift, predicted.com_velocity + 0.5 * eta * shift, predicted.zmp.copy())
        return state, error, shift

    # The gait's footstep is the point `sole_offset` ahead of the sole frame (below the ankle).

    def _sole_of(self, step) -> FlatPose:
        yaw = step.theta if isinstance(step, Footstep) else step.yaw
        o = self.settings.sole_offset
        return FlatPose(step.x - o * math.cos(yaw), step.y - o * math.sin(yaw), yaw)

    def _step_of(self, sole: FlatPose) -> FlatPose:
        o = self.settings.sole_offset
        return FlatPose(sole.x + o * math.cos(sole.yaw), sole.y + o * math.sin(sole.yaw), sole.yaw)

    def _sole_velocity(self, swing) -> np.ndarray:
        o = self.settings.sole_offset
        return swing.velocity + o * swing.yaw_rate * np.array([math.sin(swing.yaw), -math.cos(swing.yaw), 0.0])

    def _swing_position(self, progress: float | None, swing, sole_velocity: np.ndarray) -> np.ndarray:
        """The swing sole's reference at the start of the tick (see `swing_lead`), lifted by
        the clearance while the foot is in the air (``progress``: through the single support
        at the end of the tick, None on the floor)."""
        mp = self.params.mpc
        o = self.settings.sole_offset
        sole = swing.position - o * np.array([math.cos(swing.yaw), math.sin(swing.yaw), 0.0])
        position = sole - (1.0 - self.settings.swing_lead) * mp.delta * sole_velocity
        if progress is not None and progress < 1.0 - 1e-9:
            position = position + np.array([0.0, 0.0, self.settings.swing_clearance * min(1.0, progress / 0.1)])
        return position

    def _beyond_deadband(self, residual: np.ndarray) -> np.ndarray | None:
        """The part of a DCM error outside the deadband ellipse (semi-axes along and across
        the robot's heading); None inside it."""
        heading = self.gait.heading()
        c, s = math.cos(heading), math.sin(heading)
        rx, ry = float(residual[0]), float(residual[1])
        along, across = self.settings.correction.deadband
        size = math.hypot((c * rx + s * ry) / along, (-s * rx + c * ry) / across)
        if size <= 1.0:
            return None
        return residual * (1.0 - 1.0 / size)

    def _ramp(self) -> float:
        """0 → 1 smoothly over the first `height_ramp` seconds after reset."""
        ramp = self.settings.height_ramp
        s = 1.0 if ramp <= 0.0 else min(self.ticks * self.params.mpc.delta / ramp, 1.0)
        return s * s * (3.0 - 2.0 * s)
