"""One MuJoCo NAO as LoLA shows it: sensor packets from the simulated sensors, with the
imperfections of the real ones, and actuator packets applied to its servos.

No socket here (`world_sim.lola_sim` serves it): one `cycle` steps 12 ms of physics
(6 × 2 ms) with the actuator packet in force, and `sensor_packet` reads the robot as LoLA
would. What the real robot does that the world's simulated NAO does not:
- one cycle of actuation delay: the server applies the packet answering cycle k from
  cycle k+1 on (`world_sim.lola_sim`); LoLA takes no velocity feed-forward, so the model's
  velocity servo (kv) only damps (target velocity 0);
- stiffness s scales the servo gains (s·kp, s·kv): 0 is limp, as the world's body does;
- encoders quantised to `encoder_resolution` (NAO v6: 12-bit magnetic encoders,
  2π/4096 ≈ 1.5 mrad);
- IMU: every gyroscope, accelerometer and angle axis has a constant bias drawn once from
  N(0, bias std) and white noise N(0, noise std) each cycle;
- FSRs: each of the eight has a scale error drawn once from N(1, `fsr_scale_error`)
  (clipped to 0.5..1.5) and white noise N(0, `fsr_noise_kg`); they cannot read below 0;
- the accelerometer's signs and the Battery fields' order of the robot's `LolaConfig`.
The defaults (`SensorNoise`) are of the size the datasheets and teams' logs suggest; all
are options of `pursuit lola-sim`, and `SensorNoise.ideal()` turns them off.

What LoLA reports and the model has no physics for, stand-ins that only need to be
plausible (documented so nobody mistakes them for a model): current = |servo torque| ×
`AMPERES_PER_NM`; temperature rising towards ambient + `HEATING_C_PER_A2`·I² with a
`THERMAL_TIME_S` time constant; status from `STATUS_TEMPERATURES`; the battery draining
`BATTERY_DRAIN_PER_S` of its charge per second at `BATTERY_CURRENT_A`; sonar always
`SONAR_RANGE_M` (nothing in range); the hands at 0; a fixed RobotConfig of a v6's lengths.

Options a lab's bench has and a simulator can play: a hanger (`hang_height`: the torso held
by a weld at that height, feet in the air), pushes (a force on the torso for a while) and
presses of the chest button at given times.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from messages.body import JointCommand
from messages.lola import (
    CHEST_BUTTON, CYCLE_S, N_LOLA_JOINTS, TOUCH_NAMES, ActuatorPacket, Battery, LolaConfig, SensorPacket,
    lola_joints, wire_joints,
)
from messages.robot import N_JOINTS
from messages.world import RobotState
from world_sim.physics import MujocoWorld
from world_sim.scenario import RobotSpec, Scenario, SensingSpec
from world_sim.scene import START_KEYFRAME, Obstacle, RobotPlacement, scene_spec

GRAVITY = 9.81
ENCODER_RESOLUTION = 2 * math.pi / 4096  # rad, a 12-bit encoder
AMPERES_PER_NM = 1.0
AMBIENT_C = 30.0
HEATING_C_PER_A2 = 10.0
THERMAL_TIME_S = 300.0
STATUS_TEMPERATURES = (75.0, 85.0, 95.0)  # °C: status 1, 2, 3 from these on
BATTERY_CURRENT_A = -1.5  # discharging
BATTERY_DRAIN_PER_S = 1.0 / 3600.0  # an hour from full to empty
BATTERY_TEMPERATURE_C = 32.0
SONAR_RANGE_M = 5.0
ROBOT_CONFIG = ("P0000LOLASIM00000001", "6.0.0", "P0000LOLASIM00000002", "6.0.0")
DEFAULT_PUSH_S = 0.1


@dataclass(frozen=True)
class SensorNoise:
    encoder_resolution: float = ENCODER_RESOLUTION  # rad; 0: exact
    gyro_noise: float = 0.005  # rad/s, std per cycle
    gyro_bias: float = 0.005  # rad/s, std of the constant bias
    accel_noise: float = 0.05  # m/s²
    accel_bias: float = 0.1  # m/s²
    angle_noise: float = 0.002  # rad
    angle_bias: float = 0.005  # rad
    fsr_noise_kg: float = 0.02  # kg
    fsr_scale_error: float = 0.1  # std of each FSR's gain about 1

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"SensorNoise.{f.name} must be finite and >= 0, got {value!r}")

    @classmethod
    def ideal(cls) -> SensorNoise:
        return cls(**{f.name: 0.0 for f in dataclasses.fields(cls)})


@dataclass(frozen=True)
class Push:
    start_s: float
    force: tuple[float, float]  # N, world x and y, on the torso
    duration_s: float = DEFAULT_PUSH_S


@dataclass(frozen=True)
class Press:
    start_s: float
    duration_s: float = 0.3


def lola_scenario(robot: str, base: Scenario | None = None) -> Scenario:
    """A one-robot scenario at LoLA's cycle: ``robot`` where ``base`` puts it (at the
    origin without one, or when it has no robot of that name), among ``base``'s obstacles."""
    spec = None
    if base is not None:
        spec = next((r for r in base.robots if r.name == robot), None)
    spec = spec or RobotSpec(name=robot, role="pursuer", x=0.0, y=0.0, yaw=0.0)
    sensing = SensingSpec(field_of_view_rad={"pursuer": 2 * math.pi, "evader": 2 * math.pi}, max_range_m=2.0,
                          line_of_sight_rate_hz=None)
    return Scenario(name=base.name if base else "lola-sim", duration_s=base.duration_s if base else 3600.0,
                    seed=base.seed if base else 0, capture_radius_m=0.35, control_period_s=CYCLE_S,
                    robots=(dataclasses.replace(spec, role="pursuer"),),
                    obstacles=base.obstacles if base else (), sensing=sensing)


def _hung_model(placement: RobotPlacement, obstacles: tuple[Obstacle, ...], height: float) -> mujoco.MjModel:
    """The scene with the robot's torso welded to the world at ``height`` (a hanger)."""
    spec = scene_spec([placement], obstacles)
    weld = spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, name1="world", name2=f"{placement.name}/torso",
                             objtype=mujoco.mjtObj.mjOBJ_BODY)
    c, s = math.cos(placement.yaw / 2), math.sin(placement.yaw / 2)
    # Anchor, then the torso's pose relative to the world (relpose), then the torque scale.
    weld.data = [0.0, 0.0, 0.0, placement.x, placement.y, height, c, 0.0, 0.0, s, 1.0] + [0.0] * (len(weld.data) - 11)
    key = spec.key(START_KEYFRAME)
    qpos = list(key.qpos)
    qpos[2] = height
    key.qpos = qpos
    return spec.compile()


class LolaBody:
    def __init__(self, robot: str, scenario: Scenario, config: LolaConfig | None = None,
                 noise: SensorNoise | None = None, seed: int = 0, start_stiffness: float = 1.0,
                 hang_height: float | None = None, pushes: tuple[Push, ...] = (),
                 presses: tuple[Press, ...] = (), battery_charge: float = 0.9) -> None:
        if not 0.0 <= start_stiffness <= 1.0:
            raise ValueError(f"start_stiffness must be in [0, 1], got {start_stiffness!r}")
        if not 0.0 <= battery_charge <= 1.0:
            raise ValueError(f"battery_charge must be in [0, 1], got {battery_charge!r}")
        placement = scenario.robot(robot).placement()
        model = None if hang_height is None else _hung_model(placement, scenario.obstacles, hang_height)
        self.world = MujocoWorld(scenario, model=model)
        self.robot = robot
        self.config = config or LolaConfig()
        self.noise = noise or SensorNoise()
        self.pushes = pushes
        self.presses = presses
        self.hanging = hang_height is not None
        self._rng = np.random.default_rng(seed)
        n = self.noise
        self._gyro_bias = self._rng.normal(0.0, n.gyro_bias, 3) if n.gyro_bias else np.zeros(3)
        self._accel_bias = self._rng.normal(0.0, n.accel_bias, 3) if n.accel_bias else np.zeros(3)
        self._angle_bias = self._rng.normal(0.0, n.angle_bias, 2) if n.angle_bias else np.zeros(2)
        scale = self._rng.normal(1.0, n.fsr_scale_error, 8) if n.fsr_scale_error else np.ones(8)
        self.fsr_scale = np.clip(scale, 0.5, 1.5)
        handles = self.world.handles[robot]
        self._handles = handles
        self._torso = handles.torso_body
        self.targets = np.array(self.world.data.ctrl[handles.position_actuators])  # the stand keyframe's
        self.stiffness = np.full(N_JOINTS, float(start_stiffness))
        self._apply(self.targets, self.stiffness)
        self.temperature = np.full(N_JOINTS, AMBIENT_C)
        self.battery_charge = battery_charge
        self.cycles = 0

    @property
    def time(self) -> float:
        return self.world.time

    # --- actuation ------------------------------------------------------------------------

    def apply(self, packet: ActuatorPacket) -> None:
        """``packet``'s joint targets and stiffness for the servos, until the next one."""
        self._apply(wire_joints(packet.position), wire_joints(packet.stiffness))

    def _apply(self, position: np.ndarray, stiffness: np.ndarray) -> None:
        # Within the wire's sanity bounds; MuJoCo itself clamps the targets to the joint ranges.
        position = np.clip(position, -2 * math.pi, 2 * math.pi)
        self.targets = np.array(position, dtype=float)
        self.stiffness = np.array(stiffness, dtype=float)
        self.world.apply(self.robot, JointCommand(robot=self.robot, tick=0, joint_position=self.targets,
                                                  joint_velocity=np.zeros(N_JOINTS), stiffness=self.stiffness))

    def cycle(self) -> None:
        """12 ms of physics with the targets in force (and any push due), then the
        motors' and battery's stand-in state."""
        data = self.world.data
        force = self._push_force(self.time)
        data.xfrc_applied[self._torso, :2] = force
        self.world.step()
        data.xfrc_applied[self._torso, :2] = 0.0
        self.cycles += 1
        current = self._currents()
        dt = CYCLE_S
        self.temperature += dt / THERMAL_TIME_S * (AMBIENT_C + HEATING_C_PER_A2 * current ** 2 - self.temperature)
        self.battery_charge = max(0.0, self.battery_charge - BATTERY_DRAIN_PER_S * dt)

    def _push_force(self, t: float) -> tuple[float, float]:
        fx = fy = 0.0
        for push in self.pushes:
            if push.start_s <= t < push.start_s + push.duration_s:
                fx += push.force[0]
                fy += push.force[1]
        return fx, fy

    def _currents(self) -> np.ndarray:
        data, h = self.world.data, self._handles
        torque = data.actuator_force[h.position_actuators] + data.actuator_force[h.velocity_actuators]
        return np.abs(torque) * AMPERES_PER_NM

    # --- sensing ----------------------------------------------------------------------------

    def sensor_packet(self) -> SensorPacket:
        """What LoLA would send now."""
        sensed = self.world.proprioception(self.robot, self.cycles)
        n, rng = self.noise, self._rng
        position = np.array(sensed.joint_position)
        if n.encoder_resolution > 0:
            position = np.round(position / n.encoder_resolution) * n.encoder_resolution
        gyro = sensed.gyroscope + self._gyro_bias + (rng.normal(0.0, n.gyro_noise, 3) if n.gyro_noise else 0.0)
        accel = sensed.accelerometer + self._accel_bias + (rng.normal(0.0, n.accel_noise, 3) if n.accel_noise else 0.0)
        angles = sensed.torso_angles + self._angle_bias + (rng.normal(0.0, n.angle_noise, 2) if n.angle_noise else 0.0)
        fsr = sensed.foot_force / GRAVITY * self.fsr_scale + (rng.normal(0.0, n.fsr_noise_kg, 8) if n.fsr_noise_kg else 0.0)
        status = np.searchsorted(np.array(STATUS_TEMPERATURES), self.temperature, side="right")
        touch = np.zeros(len(TOUCH_NAMES))
        touch[CHEST_BUTTON] = 1.0 if self.chest_pressed(self.time) else 0.0
        battery = Battery(charge=self.battery_charge, status=0.0, current=BATTERY_CURRENT_A,
                          temperature=BATTERY_TEMPERATURE_C)
        return SensorPacket(
            position=lola_joints(position, (0.0, 0.0)), stiffness=lola_joints(self.stiffness, (0.0, 0.0)),
            temperature=lola_joints(self.temperature, (AMBIENT_C, AMBIENT_C)),
            current=lola_joints(self._currents(), (0.0, 0.0)),
            status=np.concatenate([status, np.zeros(N_LOLA_JOINTS - N_JOINTS, dtype=int)]).astype(int),
            battery=self.config.battery_array(battery),
            accelerometer=self.config.accelerometer(accel), gyroscope=self.config.gyroscope(gyro),
            angles=np.clip(angles, -math.pi, math.pi), sonar=np.full(2, SONAR_RANGE_M),
            fsr=np.clip(fsr, 0.0, None), touch=touch, robot_config=ROBOT_CONFIG)

    def chest_pressed(self, t: float) -> bool:
        return any(p.start_s <= t < p.start_s + p.duration_s for p in self.presses)

    # --- ground truth ---------------------------------------------------------------------

    def state(self) -> RobotState:
        return self.world.world_state(self.cycles, with_links=False).robots[0]

    def tilt(self) -> float:
        """The torso's z axis from the vertical, rad."""
        return math.acos(max(-1.0, min(1.0, float(self.world.data.xmat[self._torso][8]))))

    def joint_positions(self) -> np.ndarray:
        return np.array(self.world.data.qpos[self._handles.qpos_adr])
