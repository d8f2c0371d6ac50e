"""The safety layer: what the motors get, given what LoLA measured and what the agent asked.

Pure: fed one reading and the agent's newest command per LoLA cycle, with the cycle's
tick (the body's clock: tick × 12 ms), it returns the joint targets and stiffness to send,
counts every intervention and notes each with its reason (`take_notes`, which the bridge
logs). No socket, no clock, no thread: tested by feeding it cycles. The rules, with the
defaults of `SafetySettings` (why these numbers: robot_agent/bridge/README.md):

    start, reset   ramping_up: stiffness from what LoLA reports to the goal over 1 s, the
                   targets blended from the posture measured then to the goal by the same
                   fraction (the goal: the agent's command, or the posture held before any)
    on time        active: the agent's targets (a command answering this tick or the last)
    late           holding: the posture measured at the first late cycle (a command
                   answering a tick older than the last but one), at the last commanded
                   stiffness; back to active as soon as a command is on time
    silent         safe_stop: no command on time for 0.5 s (counted from the first one:
                   before any, the posture is held indefinitely) → to the safe pose over
                   1 s, then its stiffness 0.3 over 1 s; latched
    fall           fallen: the torso tilted beyond 25°, or both feet below 10 N for 0.2 s
                   after having carried the robot (≥ 20 N) → the safe pose at stiffness 0.3
                   at once; latched
    reset          the chest button held 0.1 s, or `request_reset` (the bridge's SIGUSR1):
                   a latched state ramps up again from where the robot is
    stop           ramping_down (`request_stop`, SIGINT/SIGTERM): to the safe pose over 1 s,
                   then stiffness to zero over 1 s; then off, `finished`

The safe pose is a deep crouch (`SAFE_POSE`). In every state the targets are clamped to
the joints' ranges and, from the last targets sent, to their no-load speeds
(`JointLimits`), and a joint at zero stiffness gets its measured angle, so that nothing
jumps when stiffness returns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from messages.lola import CYCLE_S
from messages.robot import JOINT_NAMES, N_JOINTS
from robot_agent.bridge.limits import JointLimits

# The safe pose: a deep crouch, soles flat (hip + knee + ankle pitch = 0), arms down by the
# sides with the elbows a little bent. The centre of mass sits low over the feet, and a
# robot that falls from it falls from a small height; at the safe stiffness it yields.
SAFE_POSE: dict[str, float] = {
    "LHipPitch": -0.90, "LKneePitch": 2.00, "LAnklePitch": -1.10,
    "RHipPitch": -0.90, "RKneePitch": 2.00, "RAnklePitch": -1.10,
    "LShoulderPitch": 1.50, "LShoulderRoll": 0.10, "LElbowYaw": -1.20, "LElbowRoll": -0.50,
    "RShoulderPitch": 1.50, "RShoulderRoll": -0.10, "RElbowYaw": 1.20, "RElbowRoll": 0.50,
}

STATES = ("ramping_up", "active", "holding", "safe_stop", "fallen", "ramping_down", "off")
LATCHED = frozenset(("safe_stop", "fallen"))
_FALL_CHECKED = frozenset(("ramping_up", "active", "holding", "safe_stop"))


@dataclass(frozen=True)
class SafetySettings:
    cycle_s: float = CYCLE_S
    ramp_up_s: float = 1.0
    ramp_down_s: float = 1.0
    watchdog_s: float = 0.5  # no command on time for this long: safe stop
    fall_tilt: float = math.radians(25.0)  # rad, of the torso's z axis from the vertical
    loaded_n: float = 20.0  # N on both feet together: the robot stands (it weighs ~53 N)
    unloaded_n: float = 10.0  # N (~1 kg): both feet carry less than this, the robot is not on them
    unloaded_s: float = 0.2  # s of that, after having stood, is a fall (or a pick-up)
    safe_move_s: float = 1.0  # to the safe pose, on a safe stop and when ramping down
    safe_stiffness: float = 0.3
    reset_press_s: float = 0.1  # the chest button held this long resets a latched state
    zero_stiffness: float = 1e-3  # at or below: the joint is limp
    limp_tolerance: float = 1e-3  # rad: a replaced target closer than this is not counted
    foot_check: bool = True  # off: a robot on a hanger whose feet are lifted and put down

    def __post_init__(self) -> None:
        for name in ("cycle_s", "ramp_up_s", "ramp_down_s", "watchdog_s", "fall_tilt", "unloaded_s",
                     "safe_move_s", "reset_press_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SafetySettings.{name} must be positive, got {getattr(self, name)!r}")
        if not 0.0 <= self.safe_stiffness <= 1.0:
            raise ValueError(f"SafetySettings.safe_stiffness must be in [0, 1], got {self.safe_stiffness!r}")
        if not 0.0 <= self.unloaded_n < self.loaded_n:
            raise ValueError("SafetySettings: unloaded_n must be below loaded_n")

    def cycles(self, seconds: float) -> int:
        return max(1, round(seconds / self.cycle_s))

    @property
    def safe_pose(self) -> np.ndarray:
        return np.array([SAFE_POSE.get(name, 0.0) for name in JOINT_NAMES])


@dataclass(frozen=True, eq=False)
class Reading:
    """What the safety layer needs of one LoLA sensor packet (wire joint order)."""

    position: np.ndarray  # (23,) rad, measured
    stiffness: np.ndarray  # (23,) as applied
    roll: float  # rad, the IMU's torso angles
    pitch: float
    foot_force: float  # N, both feet together
    chest_button: bool

    @property
    def tilt(self) -> float:
        """The torso's z axis from the vertical: roll and pitch combined."""
        return math.acos(max(-1.0, min(1.0, math.cos(self.roll) * math.cos(self.pitch))))


@dataclass(frozen=True, eq=False)
class Command:
    """The agent's newest command, already checked on the wire."""

    tick: int  # the Proprioception tick it answers
    position: np.ndarray  # (23,) rad
    stiffness: np.ndarray  # (23,) 0..1


@dataclass(frozen=True, eq=False)
class Targets:
    position: np.ndarray  # (23,) rad
    stiffness: np.ndarray  # (23,) 0..1


@dataclass
class Counters:
    late_cycles: int = 0
    holds: int = 0
    safe_stops: int = 0
    falls: int = 0
    resets: int = 0
    limit_clamps: int = 0
    speed_clamps: int = 0
    limp_targets: int = 0


@dataclass
class _Blend:
    """A move from one posture and stiffness, started at a tick."""

    start_tick: int
    position: np.ndarray
    stiffness: np.ndarray


class SafetyLayer:
    def __init__(self, settings: SafetySettings | None = None, limits: JointLimits | None = None) -> None:
        self.settings = settings or SafetySettings()
        self.limits = limits or JointLimits.from_model()
        s = self.settings
        self._safe_pose = np.clip(s.safe_pose, self.limits.lower, self.limits.upper)
        self._max_step = self.limits.speed * s.cycle_s  # rad per cycle
        self._ramp_up = s.cycles(s.ramp_up_s)
        self._ramp_down = s.cycles(s.ramp_down_s)
        self._watchdog = s.cycles(s.watchdog_s)
        self._safe_move = s.cycles(s.safe_move_s)
        self._unloaded = s.cycles(s.unloaded_s)
        self._reset_press = s.cycles(s.reset_press_s)
        self.counters = Counters()
        self.state = "ramping_up"
        self.reason = "starting: waiting for the first reading"
        self.finished = False  # ramped down: nothing more to do
        self.ramp = 0.0  # the factor of the ramp in progress (1 when none)
        self._notes: list[tuple[int, str, str]] = []
        self._tick = -1
        self._started = False  # a reading has come: the start ramp can begin
        self._blend: _Blend | None = None  # ramping_up, safe_stop, ramping_down: where the move began
        self._phase_tick = 0  # ramping_down, safe_stop: when the second phase (stiffness) began
        self._hold: np.ndarray | None = None  # the posture held while commands are late
        self._following = False  # under the ramp: whether the command is on time (else held)
        self._followed_once = False  # a command has been followed since the start or the last reset
        self._hold_stiffness = np.ones(N_JOINTS)
        self._armed = False  # a command has been on time since the start or the last reset
        self._last_on_time = -1  # tick of the last cycle with a command on time
        self._stood = False  # the feet have carried the robot since the start or the last reset
        self._unloaded_for = 0
        self._pressed_for = 0
        self._reset_requested = False
        self._stop_requested = False
        self._last = Targets(np.zeros(N_JOINTS), np.zeros(N_JOINTS))
        self._measured: np.ndarray | None = None

    # --- requests from outside (signals) --------------------------------------------------

    def request_stop(self) -> None:
        """Ramp down at the next cycle (SIGINT/SIGTERM)."""
        self._stop_requested = True

    def request_reset(self) -> None:
        """Reset a latched state at the next cycle (SIGUSR1); ignored in other states."""
        self._reset_requested = True

    def take_notes(self) -> list[tuple[int, str, str]]:
        """The interventions and state changes since the last call: (tick, kind, text)."""
        notes, self._notes = self._notes, []
        return notes

    @property
    def command_age(self) -> int:
        """Cycles since the last command on time; -1 before any."""
        return -1 if self._last_on_time < 0 else self._tick - self._last_on_time

    # --- one cycle ------------------------------------------------------------------------

    def step(self, tick: int, reading: Reading | None, command: Command | None) -> Targets:
        """The targets for LoLA cycle ``tick`` (ticks only grow); ``reading`` None when the
        cycle's sensor packet was unusable, ``command`` the newest the agent sent (any
        tick up to this one), None before the first."""
        if tick <= self._tick:
            raise ValueError(f"tick {tick} after tick {self._tick}: ticks only grow")
        elapsed = tick - self._tick if self._tick >= 0 else 1
        self._tick = tick
        if reading is not None:
            self._measured = np.asarray(reading.position, dtype=float)
            if not self._started:
                self._started = True
                self._begin_ramp_up(reading, "start")
        if not self._started:  # no reading ever: limp, nothing to hold
            return self._last
        self._requests(reading, elapsed)
        on_time = command is not None and command.tick >= tick - 1
        if on_time:
            self._armed = True
            self._last_on_time = tick
            self._hold_stiffness = np.asarray(command.stiffness, dtype=float)
        elif self._armed and self.state in ("ramping_up", "active", "holding"):
            self.counters.late_cycles += 1
        if reading is not None and self.state in _FALL_CHECKED:
            self._check_fall(reading, elapsed)
        if self._armed and self.state in ("ramping_up", "active", "holding") and self.command_age >= self._watchdog:
            self._enter_safe_stop()
        position, stiffness, from_command = self._targets(command if on_time else None)
        return self._finish(position, stiffness, from_command)

    # --- transitions ----------------------------------------------------------------------

    def _note(self, kind: str, text: str) -> None:
        self._notes.append((self._tick, kind, text))

    def _change(self, state: str, reason: str) -> None:
        if state != self.state:
            self._note("state", f"{self.state} -> {state}: {reason}")
        self.state, self.reason = state, reason

    def _begin_ramp_up(self, reading: Reading, why: str) -> None:
        measured = np.asarray(reading.position, dtype=float)
        applied = np.clip(np.asarray(reading.stiffness, dtype=float), 0.0, 1.0)
        self._blend = _Blend(self._tick, measured.copy(), applied)
        self._hold = measured.copy()
        self._following = False
        self._followed_once = False
        self._hold_stiffness = np.ones(N_JOINTS)
        self._armed = False
        self._last_on_time = -1
        self._stood = False
        self._unloaded_for = 0
        self._last = Targets(measured.copy(), applied.copy())
        self._change("ramping_up", f"{why}: stiffness ramps up over {self.settings.ramp_up_s:g} s")

    def _requests(self, reading: Reading | None, elapsed: int) -> None:
        """Stops, resets: the chest button (held, then released before it counts again)
        and the requests from signals."""
        pressed = reading is not None and reading.chest_button
        button_reset = False
        if pressed:
            self._pressed_for += elapsed
            if self._reset_press <= self._pressed_for < self._reset_press + elapsed:
                button_reset = True
        else:
            self._pressed_for = 0
        if self._stop_requested:
            self._stop_requested = False
            if self.state not in ("ramping_down", "off"):
                self._enter_ramp_down()
            return
        if button_reset or self._reset_requested:
            how = "the chest button" if button_reset else "a reset request"
            self._reset_requested = False
            if self.state in LATCHED:
                if reading is None:
                    self._note("reset", f"{how}: no valid reading to start from, still {self.state}")
                    return
                self.counters.resets += 1
                self._note("reset", f"{how}: {self.state} reset")
                self._begin_ramp_up(reading, f"reset by {how}")
            else:
                self._note("reset", f"{how}: nothing to reset in {self.state}")

    def _check_fall(self, reading: Reading, elapsed: int) -> None:
        s = self.settings
        tilt = reading.tilt
        if tilt > s.fall_tilt:
            self._enter_fallen(f"torso tilted {math.degrees(tilt):.0f} deg, beyond {math.degrees(s.fall_tilt):.0f}")
            return
        if not s.foot_check:
            return
        force = reading.foot_force
        if force >= s.loaded_n:
            self._stood = True
        if force < s.unloaded_n:
            self._unloaded_for += elapsed
            if self._stood and self._unloaded_for >= self._unloaded:
                self._enter_fallen(f"foot force lost: {force:.1f} N on both feet for "
                                   f"{self._unloaded_for * s.cycle_s:.2f} s after standing")
        else:
            self._unloaded_for = 0

    def _enter_fallen(self, reason: str) -> None:
        self.counters.falls += 1
        self._note("fall", reason)
        self._change("fallen", f"{reason}; latched until reset")

    def _enter_safe_stop(self) -> None:
        self.counters.safe_stops += 1
        age_s = self.command_age * self.settings.cycle_s
        reason = f"no command on time for {age_s:.2f} s"
        self._note("safe_stop", reason)
        self._blend = _Blend(self._tick, self._last.position.copy(), self._last.stiffness.copy())
        self._phase_tick = -1
        self._change("safe_stop", f"{reason}: to the safe pose; latched until reset")

    def _enter_ramp_down(self) -> None:
        self._note("stop", "stop requested")
        self._blend = _Blend(self._tick, self._last.position.copy(), self._last.stiffness.copy())
        # Already limp and crouched (fallen): no move, only the stiffness goes.
        self._phase_tick = self._tick if self.state == "fallen" else -1
        self._change("ramping_down", "stopping: to the safe pose, then stiffness to zero")

    # --- the targets of each state ----------------------------------------------------------

    def _targets(self, command: Command | None) -> tuple[np.ndarray, np.ndarray, bool]:
        """(position, stiffness, whether they come from the agent's command)."""
        state = self.state
        if state in ("ramping_up", "active", "holding"):
            return self._follow(command)
        if state == "fallen":
            self.ramp = 1.0
            return self._safe_pose, np.full(N_JOINTS, self.settings.safe_stiffness), False
        if state == "safe_stop":
            return self._move_then_soften(self.settings.safe_stiffness, self._ramp_down, "safe_stop")
        if state == "ramping_down":
            return self._move_then_soften(0.0, self._ramp_down, "ramping_down")
        self.ramp = 0.0  # off
        measured = self._measured if self._measured is not None else self._last.position
        return measured, np.zeros(N_JOINTS), False

    def _follow(self, command: Command | None) -> tuple[np.ndarray, np.ndarray, bool]:
        """ramping_up, active, holding: the command when on time, else the posture held;
        under the start ramp, blended from where the ramp began."""
        if command is not None:
            if not self._following and self.state != "ramping_up":
                self._note("resume", "commands on time again" if self._followed_once else "the agent's first command")
            self._following = True
            self._followed_once = True
            goal, stiffness = np.asarray(command.position, dtype=float), np.asarray(command.stiffness, dtype=float)
        else:
            if self._following:  # the first late cycle: hold the posture measured now
                self._following = False
                self._hold = (self._measured if self._measured is not None else self._last.position).copy()
                self.counters.holds += 1
                self._note("hold", f"command late: newest answers {self.command_age} cycle(s) ago; "
                                   f"holding the measured posture")
            goal, stiffness = self._hold, self._hold_stiffness
        if self.state == "ramping_up":
            blend = self._blend
            r = min(1.0, (self._tick - blend.start_tick) / self._ramp_up)
            self.ramp = r
            position = blend.position + r * (goal - blend.position)
            stiffness = blend.stiffness + r * (stiffness - blend.stiffness)
            if r >= 1.0:
                self._change("active" if self._following else "holding",
                             "ramp done, following the agent" if self._following else
                             "ramp done, holding the posture: no command yet" if not self._armed else
                             "ramp done, holding the posture: commands late")
            return position, stiffness, self._following
        self.ramp = 1.0
        if self._following and self.state == "holding":
            self._change("active", "commands on time")
        elif not self._following and self.state == "active":
            self._change("holding", "commands late: holding the measured posture")
        return goal, stiffness, self._following

    def _move_then_soften(self, final_stiffness: float, soften_cycles: int,
                          state: str) -> tuple[np.ndarray, np.ndarray, bool]:
        """To the safe pose over `safe_move_s` at the stiffness the move began with, then
        that stiffness linearly to ``final_stiffness`` over ``soften_cycles``."""
        blend = self._blend
        if self._phase_tick < 0:
            m = min(1.0, (self._tick - blend.start_tick) / self._safe_move)
            position = blend.position + m * (self._safe_pose - blend.position)
            self.ramp = 1.0
            if m >= 1.0:
                self._phase_tick = self._tick
            return position, blend.stiffness, False
        r = min(1.0, (self._tick - self._phase_tick) / soften_cycles)
        stiffness = blend.stiffness + r * (final_stiffness - blend.stiffness)
        self.ramp = 1.0 - r if state == "ramping_down" else 1.0
        if r >= 1.0 and state == "ramping_down" and not self.finished:
            self.finished = True
            self._change("off", "ramped down")
        return self._safe_pose, stiffness, False

    # --- what every state's targets go through ----------------------------------------------

    def _finish(self, position: np.ndarray, stiffness: np.ndarray, from_command: bool) -> Targets:
        s, limits = self.settings, self.limits
        position = np.asarray(position, dtype=float)
        stiffness = np.clip(np.asarray(stiffness, dtype=float), 0.0, 1.0)
        clamped = np.clip(position, limits.lower, limits.upper)
        if from_command and not np.array_equal(clamped, position):
            self.counters.limit_clamps += 1
            joint = int(np.argmax(np.abs(clamped - position)))
            self._note("limit_clamp", f"{JOINT_NAMES[joint]} target {position[joint]:.3f} rad clamped to its range")
        limp = stiffness <= s.zero_stiffness
        if self._measured is None:
            limp[:] = False
        previous = self._last.position
        change = clamped - previous
        too_fast = np.abs(change) > self._max_step
        # Only the joints too fast move by their largest step: `previous + (clamped -
        # previous)` is not always `clamped` in floating point.
        limited = np.where(too_fast, previous + np.sign(change) * self._max_step, clamped)
        if from_command and (too_fast & ~limp).any():
            self.counters.speed_clamps += 1
            joint = int(np.argmax(np.where(limp, 0.0, np.abs(change))))
            self._note("speed_clamp", f"{JOINT_NAMES[joint]} target moved at {abs(change[joint]) / s.cycle_s:.1f} "
                                      f"rad/s, clamped to {limits.speed[joint]:.2f} rad/s")
        if limp.any():
            replaced = np.where(limp, self._measured, limited)
            if from_command and np.any(np.abs(replaced - limited) > s.limp_tolerance):
                self.counters.limp_targets += 1
                self._note("limp_target", f"{int(limp.sum())} joint(s) at zero stiffness get their measured angle")
            limited = replaced
        self._last = Targets(limited, stiffness)
        return self._last
