"""Robots the world does not simulate: where each is, from the poses its pose source sends.

An external robot (``external = true`` in the scenario) has a body of its own (a real NAO
behind `pursuit nao-bridge`, or `pursuit lola-sim`), and a pose source that publishes its
torso pose in the world frame as `messages.tracking.TrackedPose` on `pose/<robot>`: a
tracker's relay (`pursuit pose-relay`), lola-sim's ground truth, or the robot's own
odometry anchored at its start pose. `PoseTrack` keeps one robot's newest trusted pose and
decides, pose by pose, whether to trust it. Pure: no I/O, no clock of its own; the world
passes its own time in.

The source's clock is not the world's. A track maps source time onto world time with an
offset fixed at the first pose it accepts (world time then − source time), so that "how
old" and "from the future" are measured in the world's time. Checks, in this order:

- time went backwards (older than the newest accepted pose, or the same time): refused.
  When the robot is lost, such a pose is a restarted source instead: the offset is taken
  again from it and it is accepted.
- from the future: its world time lies more than ``future_s`` ahead of the world: refused
  (a wrong clock; never re-anchored, so a source cannot move itself into the future).
- a jump: from the newest accepted pose it moved faster than ``max_speed_m_s`` (plus
  ``position_slack_m`` for a tracker's noise) or turned faster than ``max_turn_rate``:
  refused.
- found again: once the robot is lost (`update` said so) there is no trusted pose to jump
  from; it is found where its source puts it once ``confirm`` poses in a row agree with each
  other (none a jump from the one before), so a source that flickers between places stays
  lost, and one whose robot was carried elsewhere is followed there.
- not upright enough to be a NAO's torso is not a refusal: `fall_reason` reports it.

The robot is lost while it has received no acceptable pose for ``stale_s`` of world time
(never had one, the stream stopped, or every pose since was refused): age is counted from
a pose's arrival, so a source whose clock runs slow (a simulator falling behind the wall
clock) is late, not lost; `lost_reason` says
why, with the last refusal when there was one. Every refusal is counted by its kind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from messages import nao
from messages.angles import wrap_angle, yaw_of_quaternion
from messages.tracking import TrackedPose
from world_sim.oracle import Pose

REFUSALS = ("backwards", "future", "jump", "other_robot")
# A NAO walks at under 0.3 m/s and turns at under 1 rad/s; a falling torso moves faster,
# briefly. Beyond these a pose is a tracker's mistake (a swapped marker, a re-identified
# body), not the robot.
DEFAULT_MAX_SPEED_M_S = 1.5
DEFAULT_MAX_TURN_RATE = 6.0  # rad/s
DEFAULT_POSITION_SLACK_M = 0.05
DEFAULT_STALE_S = 0.25  # 20 cycles of LoLA's 12 ms
DEFAULT_FUTURE_S = 0.1


@dataclass(frozen=True)
class TrackLimits:
    """The bounds a pose source is held to (see the module's docstring)."""

    stale_s: float = DEFAULT_STALE_S
    future_s: float = DEFAULT_FUTURE_S
    max_speed_m_s: float = DEFAULT_MAX_SPEED_M_S
    max_turn_rate: float = DEFAULT_MAX_TURN_RATE
    position_slack_m: float = DEFAULT_POSITION_SLACK_M
    confirm: int = 3

    def __post_init__(self) -> None:
        for name in ("stale_s", "future_s", "max_speed_m_s", "max_turn_rate"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"TrackLimits.{name} must be a positive number, got {value!r}")
        if not (math.isfinite(self.position_slack_m) and self.position_slack_m >= 0):
            raise ValueError(f"TrackLimits.position_slack_m must be >= 0, got {self.position_slack_m!r}")
        if self.confirm < 1:
            raise ValueError(f"TrackLimits.confirm must be at least 1, got {self.confirm!r}")


@dataclass
class PoseTrack:
    """One external robot's pose, as trusted from its source."""

    robot: str
    limits: TrackLimits = field(default_factory=TrackLimits)
    offset: float | None = None  # world time − source time, from the first accepted pose
    last: TrackedPose | None = None  # the newest accepted pose
    last_world_time: float = -math.inf  # its time on the world's clock (source time + offset)
    last_received: float = -math.inf  # the world's clock when it came
    refused: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REFUSALS, 0))
    accepted: int = 0
    last_refusal: str | None = None
    losses: int = 0  # how often the robot went from tracked to lost
    _was_lost: bool = True
    _refused_since: str | None = None  # the last refusal since the newest accepted pose
    _candidates: list = field(default_factory=list)  # lost: the poses in a row that agree

    def offer(self, pose: TrackedPose, world_time: float) -> str | None:
        """Take ``pose``, received when the world's clock read ``world_time``: None when it
        is accepted (or, the robot lost, kept as a candidate for finding it again), else
        why it is refused (counted)."""
        if pose.robot != self.robot:
            return self._refuse("other_robot", f"a pose of {pose.robot!r} on {self.robot!r}'s key")
        lost = self._was_lost
        if self.offset is None:
            self.offset = world_time - pose.time
        elif self.last is not None and pose.time <= self.last.time:
            if not lost:
                return self._refuse("backwards", f"its time {pose.time:.3f} s is not after the last pose's "
                                                 f"{self.last.time:.3f} s (source clock)")
            self.offset = world_time - pose.time  # a restarted source
        at = pose.time + self.offset
        if at > world_time + self.limits.future_s:
            return self._refuse("future", f"from the future: {at - world_time:.3f} s ahead of the world "
                                          f"(bound {self.limits.future_s:g} s)")
        if self.last is not None and not lost:
            reason = self._jump(self.last, pose)
            if reason is not None:
                return self._refuse("jump", reason)
        elif self.last is not None:  # found again only where poses in a row agree
            reason = self._jump(self._candidates[-1], pose) if self._candidates else None
            if reason is not None:
                self._candidates.clear()
                self._candidates.append(pose)
                return self._refuse("jump", reason)
            self._candidates.append(pose)
            if len(self._candidates) < self.limits.confirm:
                return None  # not refused, not trusted yet: a candidate
            self._candidates.clear()
        self.last, self.last_world_time, self.last_received = pose, at, world_time
        self.accepted += 1
        self._was_lost = False
        self._refused_since = None
        return None

    @staticmethod
    def _jump_limits(limits: TrackLimits, last: TrackedPose, pose: TrackedPose) -> str | None:
        dt = pose.time - last.time
        distance = float(np.hypot(*(pose.base_pose[:2] - last.base_pose[:2])))
        limit = limits.max_speed_m_s * dt + limits.position_slack_m
        if distance > limit:
            return (f"a jump: {distance:.3f} m in {dt:.3f} s, more than {limits.max_speed_m_s:g} m/s "
                    f"(+{limits.position_slack_m:g} m)")
        turn = abs(wrap_angle(yaw_of_quaternion(pose.base_pose[3:]) - yaw_of_quaternion(last.base_pose[3:])))
        if turn > limits.max_turn_rate * dt + limits.position_slack_m:
            return f"a jump: turned {turn:.2f} rad in {dt:.3f} s, more than {limits.max_turn_rate:g} rad/s"
        return None

    def _jump(self, last: TrackedPose, pose: TrackedPose) -> str | None:
        """Why going from ``last`` to ``pose`` is faster than a NAO, or None."""
        return self._jump_limits(self.limits, last, pose)

    def _refuse(self, kind: str, reason: str) -> str:
        self.refused[kind] += 1
        self.last_refusal = self._refused_since = reason
        return reason

    def lost_reason(self, world_time: float) -> str | None:
        """None while the robot is tracked at ``world_time``, else why it is lost."""
        if self.last is None:
            why = "no pose yet"
        else:
            age = world_time - self.last_received
            if age <= self.limits.stale_s:
                return None
            why = f"no pose for {age:.3f} s (bound {self.limits.stale_s:g} s)"
        if self._refused_since is not None:
            why += f"; last refused: {self._refused_since}"
        return f"{self.robot} is lost: {why}"

    def update(self, world_time: float) -> str | None:
        """`lost_reason` at ``world_time``, noting a change from tracked to lost (`losses`);
        the world calls it once per tick."""
        reason = self.lost_reason(world_time)
        lost = reason is not None
        if lost and not self._was_lost:
            self.losses += 1
        self._was_lost = lost
        return reason

    def pose(self) -> Pose | None:
        """The planar pose for the sensing oracle: the newest accepted torso pose."""
        if self.last is None:
            return None
        p = self.last.base_pose
        return Pose(float(p[0]), float(p[1]), yaw_of_quaternion(p[3:]))

    def fall_reason(self) -> str | None:
        """Why the newest accepted pose is a fallen NAO's, or None."""
        if self.last is None:
            return None
        p = self.last.base_pose
        if p[2] < nao.FALL_HEIGHT:
            return f"torso at {p[2]:.2f} m, below {nao.FALL_HEIGHT:.2f} m (tracked)"
        _, x, y, _ = (float(v) for v in p[3:])
        # The torso's z axis in the world: its vertical component is 1 − 2(x² + y²).
        tilt = math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y))))
        if tilt > nao.FALL_TILT:
            return f"torso tilted {math.degrees(tilt):.0f} degrees (tracked)"
        return None

    def summary(self) -> dict[str, object]:
        return {"accepted": self.accepted, "refused": dict(self.refused), "losses": self.losses,
                "last_refusal": self.last_refusal}


__all__ = ["PoseTrack", "REFUSALS", "TrackLimits"]
