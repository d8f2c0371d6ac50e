"""What a real robot's body reports about its own safety (body → recorder, launcher, lab).

A NAO's bridge (`pursuit nao-bridge`, robot_agent/bridge) stands between the agent and
LoLA and overrides the agent when it must: it ramps stiffness, holds the posture when
commands come late, stops the robot when they stop, drops to a safe pose when the robot
falls, and clamps targets to the joints' limits and speeds. `BodyStatus` on
`body/<robot>` says which of these it is doing and counts every intervention since the
bridge started; the counters only grow, so a reader that misses a status loses nothing
but the moment. Times are the body's own clock (its LoLA cycles × 12 ms), like its
`Proprioception`.
"""

from __future__ import annotations

from messages.codec import Message, message
from messages.fields import Choice, Float, Int, Name, Optional, Text, wire
from messages.lola import JOINT_STATUS_MAX

BODY_STATES: tuple[str, ...] = (
    "ramping_up",  # stiffness rising from what it was towards the commanded, at start or after a reset
    "active",  # following the agent's commands (clamped)
    "holding",  # commands late, or none yet: the posture measured when it began is held
    "safe_stop",  # no command for too long: moving to the safe pose, latched until reset
    "fallen",  # a fall detected: low-stiffness safe pose, latched until reset
    "ramping_down",  # stopping (SIGINT/SIGTERM): to the safe pose, then stiffness to zero
    "off",  # no stiffness: after ramping down, or a bridge that only reads (check mode)
)
# The intervention counters of BodyStatus, in the order the bridge's log names them.
INTERVENTIONS: tuple[str, ...] = (
    "late_cycles", "holds", "safe_stops", "falls", "resets", "limit_clamps", "speed_clamps",
    "limp_targets", "bad_commands", "bad_packets", "skipped_packets", "slow_cycles",
)
MAX_REASON_TEXT = 160
MAX_TEMPERATURE = 200.0  # °C, a sanity bound like Proprioception's


@message
class BodyStatus(Message):
    """The body's safety state at one of its cycles."""

    robot: str = wire(Name(), doc="the robot this body is")
    tick: int = wire(Int(lo=0), doc="the body's cycle counter (the tick of its Proprioception)")
    time: float = wire(Float(lo=0.0), unit="s", doc="the body's own clock")
    state: str = wire(Choice(BODY_STATES), doc="what the safety layer is doing")
    reason: str = wire(Text(MAX_REASON_TEXT), doc="why it is in this state, for humans")
    ramp: float = wire(Float(lo=0.0, hi=1.0), unit="1", doc="the stiffness ramp's factor on the commanded stiffness")
    command_age: int = wire(Int(lo=-1), doc="cycles since the last command on time; -1 before any")
    cycle_ms: float = wire(Float(lo=0.0), unit="ms", doc="the last cycle's packet in to packet out")
    # Interventions since the bridge started (cycles for conditions, events for transitions).
    late_cycles: int = wire(Int(lo=0), doc="cycles whose newest command answered a tick older than the last but one")
    holds: int = wire(Int(lo=0), doc="times the measured posture was held because commands came late")
    safe_stops: int = wire(Int(lo=0), doc="times no command came for the watchdog's time")
    falls: int = wire(Int(lo=0), doc="falls detected (tilt or foot force lost)")
    resets: int = wire(Int(lo=0), doc="latched states reset (chest button, SIGUSR1)")
    limit_clamps: int = wire(Int(lo=0), doc="cycles with a target clamped to a joint limit")
    speed_clamps: int = wire(Int(lo=0), doc="cycles with a target clamped to a joint speed")
    limp_targets: int = wire(Int(lo=0), doc="cycles where a joint at zero stiffness got its measured angle instead of its target")
    bad_commands: int = wire(Int(lo=0), doc="commands refused (malformed, another robot, a tick not sensed yet)")
    bad_packets: int = wire(Int(lo=0), doc="LoLA sensor packets refused (malformed)")
    skipped_packets: int = wire(Int(lo=0), doc="LoLA sensor packets skipped because newer ones were waiting")
    slow_cycles: int = wire(Int(lo=0), doc="cycles whose packet in to packet out took longer than a LoLA cycle")
    # The motors and the battery, as LoLA reports them.
    hottest_joint: str = wire(Name(), doc="the joint with the highest temperature")
    hottest_temperature: float = wire(Float(lo=-50.0, hi=MAX_TEMPERATURE), unit="degC", doc="its temperature")
    worst_status_joint: str = wire(Name(), doc="the joint with the highest (worst) LoLA status")
    worst_status: int = wire(Int(lo=0, hi=JOINT_STATUS_MAX), doc="0 normal … 3 critical")
    battery_charge: float | None = wire(Optional(Float(lo=0.0, hi=1.0)), unit="1", doc="fraction of a full charge")
    battery_current: float | None = wire(Optional(Float()), unit="A", doc="the battery's current")
    battery_temperature: float | None = wire(Optional(Float(lo=-50.0, hi=MAX_TEMPERATURE)), unit="degC",
                                              doc="the battery's temperature")

    def interventions(self) -> dict[str, int]:
        return {name: getattr(self, name) for name in INTERVENTIONS}


__all__ = ["BODY_STATES", "INTERVENTIONS", "BodyStatus"]
