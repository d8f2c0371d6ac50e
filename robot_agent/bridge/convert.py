"""LoLA ⇄ the wire: a sensor packet as the `Proprioception` a simulated NAO would send, an
agent's `JointCommand` as the safety layer's input, and the layer's targets as a LoLA
actuator packet.

The Proprioception has the fields the world fills for a MuJoCo NAO, in the same frames,
so the agent cannot tell the bodies apart:
- joints: LoLA's 25 entries without the hands (`messages.lola.wire_joints`);
- joint velocities: LoLA measures none. They are the differences of successive encoder
  readings over the cycles between them, low-passed with time constant
  `velocity_time_constant` (an encoder step of 1.5 mrad over one 12 ms cycle is
  0.13 rad/s of noise unfiltered);
- accelerometer: LoLA's, its signs turned into ours (the specific force in the torso
  frame: about (0, 0, +9.81) standing still) by the robot's `LolaConfig`; gyroscope
  likewise. The IMU board's axes are the torso's, and the world's simulated IMU reads at
  the same point (`messages.nao.IMU_POSITION`), so signs are the whole conversion; torso
  angles: LoLA's roll and pitch as they are (both the IMU filter's: roll about x, pitch
  about y, positive leaning forward);
- foot forces: LoLA's kilograms × g, in newtons, negative calibration residue kept
  (within the wire's bounds);
- centre of pressure per foot: the FSR-weighted mean of the FSR positions
  (`messages.nao.FSR_POSITIONS`, sole frame); (0, 0) on a foot carrying less than
  `COP_MIN_FORCE_N`, as the world reports a foot without contact;
- stiffness as applied, currents, temperatures, the joints' status and the battery charge
  (per `LolaConfig.battery_order`).
Readings outside the wire's sanity bounds (a broken sensor) are clipped to them and
counted (`Converter.clipped`), never refused: the wire would drop the whole measurement.
"""

from __future__ import annotations

import math

import numpy as np

from messages import nao
from messages.body import (
    CENTER_OF_PRESSURE_BOUND, FOOT_FORCE_RANGE, JOINT_ANGLE_BOUND, JOINT_SPEED_BOUND, JointCommand, Proprioception,
)
from messages.lola import (
    CYCLE_S, HANDS, JOINT_STATUS_MAX, N_LOLA_JOINTS, ActuatorPacket, LolaConfig, SensorPacket, lola_joints,
    wire_joints,
)
from messages.robot import FOOT_NAMES, JOINT_NAMES, N_JOINTS
from messages.safety import MAX_TEMPERATURE
from robot_agent.bridge.safety import Command, Reading, Targets

GRAVITY = 9.81  # m/s², kg of FSR load to newtons
COP_MIN_FORCE_N = 1.0  # below this a foot's FSRs say nothing about where it presses
VELOCITY_TIME_CONSTANT_S = 0.02
HAND_STIFFNESS = 0.0  # our model has no hands: LoLA's stay limp, at their measured angle
_TEMPERATURE_RANGE = (-50.0, MAX_TEMPERATURE)

# The chest LED says what the safety layer does: a lab sees it across the room.
STATE_COLOURS: dict[str, tuple[float, float, float]] = {
    "ramping_up": (0.0, 0.0, 1.0), "active": (0.0, 1.0, 0.0), "holding": (1.0, 0.6, 0.0),
    "safe_stop": (1.0, 0.0, 0.0), "fallen": (1.0, 0.0, 0.0), "ramping_down": (0.0, 0.0, 1.0),
    "off": (0.0, 0.0, 0.0),
}
EAR_LEDS = 10


class Converter:
    """One robot's conversions, with the state they need: the last encoder reading (for
    velocities) and the count of clipped readings."""

    def __init__(self, robot: str, config: LolaConfig | None = None,
                 velocity_time_constant: float = VELOCITY_TIME_CONSTANT_S, cycle_s: float = CYCLE_S) -> None:
        self.robot = robot
        self.config = config or LolaConfig()
        self.cycle_s = cycle_s
        self.velocity_time_constant = velocity_time_constant
        self.clipped = 0
        self._last_position: np.ndarray | None = None
        self._last_tick = -1
        self._velocity = np.zeros(N_JOINTS)
        self._fsr_points = tuple(nao.FSR_POSITIONS[foot] for foot in FOOT_NAMES)  # per foot: 4 × (x, y) m, sole frame

    # --- LoLA → wire ------------------------------------------------------------------------

    def proprioception(self, packet: SensorPacket, tick: int) -> Proprioception:
        """``packet`` as the body's measurement of ``tick`` (its time: tick × cycle)."""
        position = self._bounded(wire_joints(packet.position), -JOINT_ANGLE_BOUND, JOINT_ANGLE_BOUND)
        velocity = self._bounded(self._joint_velocity(position, tick), -JOINT_SPEED_BOUND, JOINT_SPEED_BOUND)
        forces = self._bounded(packet.fsr * GRAVITY, *FOOT_FORCE_RANGE)
        # LoLA's packet holds |angle| ≤ π up to float32 rounding, which is all a clip removes here.
        roll, pitch = np.clip(packet.angles, -math.pi, math.pi).tolist()
        battery = self.config.battery(packet.battery)
        return Proprioception(
            robot=self.robot, tick=tick, time=tick * self.cycle_s,
            joint_position=position, joint_velocity=velocity,
            accelerometer=self.config.accelerometer(packet.accelerometer),
            gyroscope=self.config.gyroscope(packet.gyroscope),
            torso_angles=np.array([roll, pitch]), foot_force=forces,
            center_of_pressure=self.center_of_pressure(forces),
            joint_stiffness=wire_joints(packet.stiffness),
            joint_current=wire_joints(packet.current),
            joint_temperature=self._bounded(wire_joints(packet.temperature), *_TEMPERATURE_RANGE),
            joint_status=wire_joints(packet.status).astype(float),
            battery_charge=self._bounded_number(battery.charge, 0.0, 1.0),
        )

    def reading(self, packet: SensorPacket) -> Reading:
        roll, pitch = packet.angles.tolist()
        return Reading(position=wire_joints(packet.position), stiffness=wire_joints(packet.stiffness),
                       roll=roll, pitch=pitch, foot_force=float(packet.fsr.sum()) * GRAVITY,
                       chest_button=packet.chest_button > 0.5)

    def center_of_pressure(self, forces: np.ndarray) -> np.ndarray:
        """Rows left, right: the FSR-weighted mean of the FSR positions (sole frame, m).
        On Python floats: eight numbers, where numpy's per-call cost would dominate."""
        cop = [0.0, 0.0, 0.0, 0.0]
        values = forces.tolist()
        for row, points in enumerate(self._fsr_points):
            f = [v if v > 0.0 else 0.0 for v in values[4 * row:4 * row + 4]]
            total = f[0] + f[1] + f[2] + f[3]
            if total >= COP_MIN_FORCE_N:
                cop[2 * row] = sum(w * x for w, (x, _) in zip(f, points)) / total
                cop[2 * row + 1] = sum(w * y for w, (_, y) in zip(f, points)) / total
        bound = CENTER_OF_PRESSURE_BOUND
        return np.array([min(max(c, -bound), bound) for c in cop]).reshape(2, 2)

    def _joint_velocity(self, position: np.ndarray, tick: int) -> np.ndarray:
        """Filtered differences of the encoder readings, over the cycles between them."""
        if self._last_position is not None and tick > self._last_tick:
            dt = (tick - self._last_tick) * self.cycle_s
            raw = (position - self._last_position) / dt
            blend = dt / (self.velocity_time_constant + dt)
            self._velocity = self._velocity + blend * (raw - self._velocity)
        self._last_position = position.copy()
        self._last_tick = tick
        return self._velocity

    def _bounded(self, values: np.ndarray, lo: float, hi: float) -> np.ndarray:
        """``values`` within [lo, hi]: as they are in the common case, else clipped and counted."""
        if lo <= values.min() and values.max() <= hi:
            return values
        self.clipped += 1
        return np.clip(values, lo, hi)

    def _bounded_number(self, value: float, lo: float, hi: float) -> float:
        if lo <= value <= hi:
            return value
        self.clipped += 1
        return min(max(value, lo), hi)

    # --- wire → safety layer → LoLA --------------------------------------------------------

    @staticmethod
    def command(command: JointCommand) -> Command:
        return Command(tick=command.tick, position=command.joint_position, stiffness=command.stiffness)

    @staticmethod
    def actuators(targets: Targets, packet: SensorPacket | None, state: str, battery_charge: float | None) -> ActuatorPacket:
        """The LoLA packet for the safety layer's ``targets``: the hands limp at their
        measured angle (0 without a reading), the chest LED the state's colour, the ears
        the battery charge (lit LEDs out of ten), everything else dark, the sonar off."""
        hands = wire_hands(packet)
        ears = np.zeros(EAR_LEDS)
        if battery_charge is not None:
            ears[:round(battery_charge * EAR_LEDS)] = 1.0
        return ActuatorPacket(
            position=lola_joints(targets.position, hands),
            stiffness=lola_joints(targets.stiffness, (HAND_STIFFNESS, HAND_STIFFNESS)),
            chest=np.array(STATE_COLOURS[state]), l_ear=ears, r_ear=ears, sonar=(False, False))


def wire_hands(packet: SensorPacket | None) -> np.ndarray:
    """LoLA's two hand angles of ``packet`` (zeros without one)."""
    return np.zeros(len(HANDS)) if packet is None else packet.position[N_JOINTS:N_LOLA_JOINTS]


def hottest(packet: SensorPacket) -> tuple[str, float]:
    """The hottest of the wire's joints and its temperature."""
    temperatures = wire_joints(packet.temperature)
    joint = int(np.argmax(temperatures))
    return JOINT_NAMES[joint], float(np.clip(temperatures[joint], *_TEMPERATURE_RANGE))


def worst_status(packet: SensorPacket) -> tuple[str, int]:
    statuses = wire_joints(packet.status)
    joint = int(np.argmax(statuses))
    return JOINT_NAMES[joint], int(min(statuses[joint], JOINT_STATUS_MAX))
