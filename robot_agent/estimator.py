"""Proprioceptive state estimation: where the robot is in its own odometry frame, from joint
encoders, the IMU's torso angles and the eight foot forces, never from the world.

Odometry frame. It is carried by the support foot: the support sole lies flat on the floor
(z = 0) at an anchor pose (x, y, yaw), and everything else hangs off it through the joint
angles. When the support changes (announced by the gait timeline, or seen on the FSRs) the
new support sole's anchor is its estimated pose at that instant, flattened; so odometry
drifts only by what is lost at each switch (foot slip, the flattening), not per tick.

Torso tilt. Two sources: kinematics (assume the support sole is flat: exact and noise-free
when it is, wrong when the foot rolls onto an edge) and the IMU angles (right on average,
but a real NAO's filter is noisy and lags during steps). We estimate the support sole's own
tilt (roll, pitch): the IMU's gravity direction carried into the sole frame through the
joint angles is a measurement of it, which we low-pass with `tilt_time_constant` (0: trust
the IMU outright; large: the flat-foot assumption). The torso orientation is then the sole's
(that tilt, the anchor's heading) composed with the joint chain. A static foot tilt is thus
learnt in about that time while step-rate IMU noise is rejected, and the heading stays the
anchor's: the IMU has no say in it.

CoM. Forward kinematics gives the CoM position; its velocity comes from a Kalman filter on
the LIP model c'' = eta^2 (c - p) driven by the measured ZMP p (both horizontal axes), which
gives a velocity without the lag of a differentiating low-pass; the height has a plain
constant-velocity model. The accelerometer and the gyroscope are not used (yet).

Measured ZMP: the force-weighted mean of the FSR points, placed with the estimated sole
poses, when the feet carry any load.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from messages import nao
from messages.robot import FOOT_NAMES, FSR_NAMES, N_JOINTS
from robot_agent.kinematics.configuration import Configuration
from robot_agent.kinematics.frames import FlatPose, roll_pitch_of, rotation_from_euler
from robot_agent.params import EstimatorSettings, MpcParams
from robot_agent.robot_model import Foot, RobotModel, check_foot, load_robot_model, other_foot

_FSR_PER_FOOT = len(FSR_NAMES) // len(FOOT_NAMES)
_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False
_LIP_HEIGHT_RANGE = (0.1, 0.5)  # m, keeps eta sane when a bad reading puts the ZMP anywhere


@dataclass(frozen=True, eq=False)
class ProprioceptiveReading:
    """One tick of sensing, as `messages.body.Proprioception` carries it."""

    joint_position: np.ndarray  # (23,) rad, wire order
    torso_angles: np.ndarray  # (2,) rad, roll and pitch (Z-Y-X Euler) from the IMU's filter
    foot_force: np.ndarray  # (8,) N, messages.robot.FSR_NAMES order
    accelerometer: np.ndarray | None = None  # (3,) m/s², torso frame; unused
    gyroscope: np.ndarray | None = None  # (3,) rad/s, torso frame; unused

    def __post_init__(self) -> None:
        for name, size in (("joint_position", N_JOINTS), ("torso_angles", 2), ("foot_force", len(FSR_NAMES))):
            array = np.array(getattr(self, name), dtype=float)
            if array.shape != (size,) or not np.isfinite(array).all():
                raise ValueError(f"ProprioceptiveReading.{name} must be {size} finite values")
            object.__setattr__(self, name, array)


@dataclass(frozen=True, eq=False)
class EstimatedState:
    """All in the odometry frame. `zmp` is None when no foot carries load."""

    support: Foot
    support_pose: FlatPose  # the support sole's anchor
    torso: pin.SE3
    com: np.ndarray  # (3,) filtered (before filtering: the kinematic CoM)
    com_velocity: np.ndarray  # (3,) filtered (before filtering: zero)
    kinematic_com: np.ndarray  # (3,) this tick's forward kinematics, unfiltered
    soles: dict[str, pin.SE3]
    zmp: np.ndarray | None
    foot_load: dict[str, float]  # N per foot
    contact: dict[str, bool]

    def sole(self, foot: str) -> pin.SE3:
        return self.soles[check_foot(foot)]


class ComFilter:
    """Kalman filter of (position, velocity) per axis. Horizontal axes follow the LIP driven
    by the measured ZMP (or coast at constant velocity without one); the vertical axis
    coasts. Covariances are shared by axes with the same model.

    The 2x2 algebra is written out on floats: with numpy it was a dozen array calls a tick
    for a few dozen multiplications. Matrices are (a00, a01, a10, a11); covariances, which
    stay symmetric, (p00, p01, p11)."""

    def __init__(self, dt: float, position_noise: float, acceleration_noise: float):
        self.dt = dt
        self._r = position_noise**2
        g0, g1 = 0.5 * dt * dt, dt
        w = acceleration_noise**2
        self._q = (g0 * g0 * w, g0 * g1 * w, g1 * g1 * w)  # g g^T times the noise
        self._coast = (1.0, dt, 0.0, 1.0)
        self.state = np.zeros((2, 3))  # rows: position, velocity; columns: x, y, z
        self._p_horizontal = (1.0, 0.0, 1.0)
        self._p_vertical = (1.0, 0.0, 1.0)

    def reset(self, position: np.ndarray, velocity: np.ndarray | None = None) -> None:
        self.state[0] = position
        self.state[1] = 0.0 if velocity is None else velocity
        initial = (self._r, 0.0, 0.05**2)  # at rest give or take 5 cm/s
        self._p_horizontal, self._p_vertical = initial, initial

    def shift(self, offset: np.ndarray) -> None:
        """The odometry frame moved under the CoM (a re-anchoring): move the state with it."""
        self.state[0] += offset

    def update(self, measured: np.ndarray, zmp: np.ndarray | None) -> None:
        (x, y, z), (vx, vy, vz) = self.state.tolist()
        if zmp is None:
            a, zx, zy, d0, d1 = self._coast, 0.0, 0.0, 0.0, 0.0
        else:
            zx, zy, zz = float(zmp[0]), float(zmp[1]), float(zmp[2])
            height = min(max(z - zz, _LIP_HEIGHT_RANGE[0]), _LIP_HEIGHT_RANGE[1])
            eta = math.sqrt(nao.GRAVITY / height)
            ch, sh = math.cosh(eta * self.dt), math.sinh(eta * self.dt)
            a, d0, d1 = (ch, sh / eta, eta * sh, ch), 1.0 - ch, -eta * sh
        a00, a01, a10, a11 = a
        x, vx = a00 * x + a01 * vx + d0 * zx, a10 * x + a11 * vx + d1 * zx
        y, vy = a00 * y + a01 * vy + d0 * zy, a10 * y + a11 * vy + d1 * zy
        z = z + self.dt * vz
        self._p_horizontal, (g0, g1) = self._predicted_gain(a, self._p_horizontal)
        mx, my, mz = float(measured[0]), float(measured[1]), float(measured[2])
        x, vx = x + g0 * (mx - x), vx + g1 * (mx - x)
        y, vy = y + g0 * (my - y), vy + g1 * (my - y)
        self._p_vertical, (g0, g1) = self._predicted_gain(self._coast, self._p_vertical)
        z, vz = z + g0 * (mz - z), vz + g1 * (mz - z)
        self.state[:] = ((x, y, z), (vx, vy, vz))

    def _predicted_gain(self, a: tuple, p: tuple) -> tuple[tuple, tuple[float, float]]:
        """The covariance after predicting with a and correcting with a position
        measurement, and the Kalman gain of that correction (position, velocity)."""
        a00, a01, a10, a11 = a
        p00, p01, p11 = p
        q00, q01, q11 = self._q
        m00, m01 = a00 * p00 + a01 * p01, a00 * p01 + a01 * p11  # a p
        m10, m11 = a10 * p00 + a11 * p01, a10 * p01 + a11 * p11
        n00 = m00 * a00 + m01 * a01 + q00  # a p a^T + q
        n01 = m00 * a10 + m01 * a11 + q01
        n11 = m10 * a10 + m11 * a11 + q11
        g0, g1 = n00 / (n00 + self._r), n01 / (n00 + self._r)
        return (n00 - g0 * n00, n01 - g0 * n01, n11 - g1 * n01), (g0, g1)


def _fsr_points() -> dict[str, np.ndarray]:
    return {foot: np.array([[x, y, 0.0] for x, y in nao.FSR_POSITIONS[foot]]) for foot in FOOT_NAMES}


class ProprioceptiveEstimator:
    """``dt``: the time between updates, the control period (`mpc.delta`)."""

    def __init__(self, robot: RobotModel | None = None, settings: EstimatorSettings | None = None,
                 dt: float = MpcParams.delta):
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"the estimator's time step must be > 0, got {dt!r}")
        self.robot = robot if robot is not None else load_robot_model()
        self.settings = settings if settings is not None else EstimatorSettings()
        self.dt = dt
        self._kinematics = Configuration(self.robot, self.robot.configuration(self.robot.stand), jacobians=False)
        self._soles_in_torso: dict[str, pin.SE3] = {}  # this tick's sole poses in the torso frame
        self._com_filter = ComFilter(dt, self.settings.com_noise, self.settings.com_acceleration_noise)
        self._fsr_points = _fsr_points()
        self._support: Foot | None = None
        self._anchor: FlatPose | None = None
        self._sole_tilt = np.zeros(2)  # support sole (roll, pitch)
        self.state: EstimatedState | None = None

    def reset(self, reading: ProprioceptiveReading, support: Foot, support_pose: FlatPose) -> EstimatedState:
        """Start the odometry frame with the `support` sole at `support_pose`; the sole's tilt
        starts at what this reading's IMU says, the CoM at rest."""
        self._support, self._anchor = check_foot(support), support_pose
        self._evaluate_joints(reading)
        self._sole_tilt = self._measured_sole_tilt(reading, support)
        state = self._estimate(reading, support, support_pose)
        self._com_filter.reset(state.kinematic_com)
        self.state = self._with_filtered_com(state)
        return self.state

    def update(self, reading: ProprioceptiveReading, support: Foot | None = None) -> EstimatedState:
        """One tick. `support`: the support foot if the caller knows it (a landing it
        scheduled); otherwise the FSRs decide when `detect_support` is on."""
        if self._support is None or self._anchor is None:
            raise RuntimeError("ProprioceptiveEstimator.reset must be called before update")
        self._evaluate_joints(reading)
        self._filter_tilt(reading)
        state = self._estimate(reading, self._support, self._anchor)
        new_support = self._next_support(state, support)
        if new_support != self._support:
            self._anchor = FlatPose.projected(state.sole(new_support))
            self._support = new_support
            self._sole_tilt = np.array(roll_pitch_of(state.sole(new_support).rotation))
            before = state.kinematic_com
            state = self._estimate(reading, new_support, self._anchor)
            self._com_filter.shift(state.kinematic_com - before)
        self._com_filter.update(state.kinematic_com, state.zmp)
        self.state = self._with_filtered_com(state)
        return self.state

    def _evaluate_joints(self, reading: ProprioceptiveReading) -> None:
        self._kinematics.update(self.robot.configuration(reading.joint_position), jacobians=False)
        self._soles_in_torso = {foot: self._kinematics.sole_pose(foot) for foot in FOOT_NAMES}

    def _measured_sole_tilt(self, reading: ProprioceptiveReading, support: Foot) -> np.ndarray:
        """The support sole's roll and pitch that the IMU angles imply: gravity's direction
        in the torso, carried into the sole frame by the joint chain."""
        gravity_in_torso = rotation_from_euler(reading.torso_angles[0], reading.torso_angles[1], 0.0)[2]
        g = self._soles_in_torso[support].rotation.T @ gravity_in_torso
        return np.array([math.atan2(g[1], g[2]), math.asin(max(-1.0, min(1.0, -g[0])))])

    def _filter_tilt(self, reading: ProprioceptiveReading) -> None:
        blend = self.dt / (self.settings.tilt_time_constant + self.dt)
        self._sole_tilt += blend * (self._measured_sole_tilt(reading, self._support) - self._sole_tilt)

    def _estimate(self, reading: ProprioceptiveReading, support: Foot, anchor: FlatPose) -> EstimatedState:
        sole = rotation_from_euler(self._sole_tilt[0], self._sole_tilt[1], anchor.yaw)
        sole_in_torso = self._soles_in_torso[support]
        rotation = sole @ sole_in_torso.rotation.T
        # The support sole's origin stays on the anchor whatever tilt the IMU adds.
        torso = pin.SE3(rotation, np.array([anchor.x, anchor.y, 0.0]) - rotation @ sole_in_torso.translation)
        soles = {foot: torso * pose for foot, pose in self._soles_in_torso.items()}
        forces = np.maximum(reading.foot_force, 0.0)
        per_foot = forces.reshape(len(FOOT_NAMES), _FSR_PER_FOOT)
        load = dict(zip(FOOT_NAMES, per_foot.sum(axis=1).tolist()))
        contact = {foot: load[foot] >= self.settings.contact_force for foot in FOOT_NAMES}
        com = torso.act(self._kinematics.com())
        return EstimatedState(
            support=support, support_pose=anchor, torso=torso,
            com=com, com_velocity=_ZERO3, kinematic_com=com,
            soles=soles, zmp=self._zmp(per_foot, load, soles), foot_load=load, contact=contact,
        )

    def _zmp(self, per_foot: np.ndarray, load: dict[str, float], soles: dict[str, pin.SE3]) -> np.ndarray | None:
        """Sum over FSR points of f (R p + t) = R (sum f p) + (sum f) t, per foot."""
        total = sum(load.values())
        if total < self.settings.contact_force:
            return None
        moment = np.zeros(3)
        for foot, f in zip(FOOT_NAMES, per_foot):
            sole = soles[foot]
            moment += sole.rotation @ (f @ self._fsr_points[foot]) + load[foot] * sole.translation
        return moment / total

    def _next_support(self, state: EstimatedState, announced: Foot | None) -> Foot:
        if announced is not None:
            return check_foot(announced)
        if not self.settings.detect_support:
            return state.support
        other = other_foot(state.support)
        total = state.foot_load["left"] + state.foot_load["right"]
        if state.contact[other] and state.foot_load[other] > self.settings.switch_fraction * total:
            return other
        return state.support

    def _with_filtered_com(self, state: EstimatedState) -> EstimatedState:
        filtered = self._com_filter.state
        return EstimatedState(
            support=state.support, support_pose=state.support_pose, torso=state.torso,
            com=filtered[0].copy(), com_velocity=filtered[1].copy(), kinematic_com=state.kinematic_com,
            soles=state.soles, zmp=state.zmp, foot_load=state.foot_load, contact=state.contact,
        )
