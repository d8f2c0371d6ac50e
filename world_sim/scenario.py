"""A scenario: the static description of one episode, read from a TOML file.

    name = "cylinder"
    description = "for humans"          # optional
    duration_s = 60.0
    seed = 1
    capture_radius_m = 0.3
    control_period_s = 0.01

    [[obstacles]]                       # kind = "cylinder" (radius) or "box" (half_x, half_y)
    kind = "cylinder"
    x = -0.6
    y = 0.25
    radius = 0.3
    height = 0.5                        # optional, m

    [[robots]]
    name = "red"
    role = "pursuer"                    # or "evader"
    x = -1.2
    y = 0.0
    yaw = 0.0
    field_of_view_rad = 3.14            # optional: this robot's own, beats [sensing]
    external = false                    # optional: true, the world does not simulate it (a
                                        # real NAO, or lola-sim): it takes the robot's torso
                                        # pose from pose/<robot> (world_sim.external)

    [sensing]                           # optional; one field of view for robots and obstacles
    field_of_view_rad = 6.283185307179586    # one number for everyone (default 2π),
    # field_of_view_rad = { pursuer = 6.28, evader = 3.14 }   # or one per role
    max_range_m = 2.0                   # of obstacle sensing (line of sight has none, A2)
    line_of_sight_rate_hz = 25.0        # a camera's rate, rounded to whole ticks; default: every tick
    bearing_noise_std_rad = 0.0
    range_noise_std_m = 0.0
    noise_seed = 7                      # optional; default: the scenario's seed

    [controller]                        # passed to the agents untouched; they validate it
    velocity = { v_bar = 0.1, k = 0.2 }

Every key is checked: an unknown key, a wrong type or an out-of-range value raises
`ScenarioError` naming the field (``robots[1].role: ...``), so a typo never silently
falls back to a default. So is the start: each robot's body (a disc of
`messages.nao.FOOTPRINT_RADIUS` about its torso) must stand `START_MARGIN_M` clear of every
obstacle and of every other robot's body, or it would start in contact and fall. The world frame is the scenario's: z up, x and origin where the
file puts them; `Scenario.transformed` moves the whole world rigidly, which must change
nothing any robot can observe.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from messages import nao
from messages.angles import FULL_CIRCLE, wrap_angle
from messages.names import name_problem
from messages.telemetry import ROLES
from messages.world import MAX_OBSTACLES, MAX_ROBOTS
from world_sim.scene import Obstacle, RobotPlacement, signed_distance

MAX_NAME_TEXT = 64  # EpisodeInfo.scenario's bound
HIGH_BOUND_SLACK = 1e-3
DEFAULT_OBSTACLE_HEIGHT = 0.5  # m, taller than a NAO's camera would need to see over it
# m, free space around each robot's body at the start: its first steps sway it by a few
# centimetres, and MuJoCo's contact margins must not touch before it has moved.
START_MARGIN_M = 0.05


class ScenarioError(ValueError):
    """A scenario file or table is malformed; the text names the field and the problem."""


@dataclass(frozen=True)
class RobotSpec:
    """A robot of the scenario: its role and where its torso starts (world frame)."""

    name: str
    role: str
    x: float
    y: float
    yaw: float = 0.0
    field_of_view_rad: float | None = None  # None: the [sensing] value for its role
    # True: the world does not simulate it; its body is elsewhere (a NAO bridge) and its pose
    # comes from a pose source on pose/<robot> (world_sim.external).
    external: bool = False

    def placement(self) -> RobotPlacement:
        return RobotPlacement(self.name, self.x, self.y, self.yaw)


@dataclass(frozen=True)
class SensingSpec:
    """What the world's sensing oracle may tell the robots (assumptions A2, A3)."""

    field_of_view_rad: Mapping[str, float]  # by role; full angle centred on the torso's x axis
    max_range_m: float  # obstacle sensing
    line_of_sight_rate_hz: float | None  # None: a fresh measurement every control tick
    bearing_noise_std_rad: float = 0.0
    range_noise_std_m: float = 0.0
    noise_seed: int | None = None  # None: the scenario's seed


@dataclass(frozen=True)
class Scenario:
    name: str
    duration_s: float
    seed: int
    capture_radius_m: float
    control_period_s: float
    robots: tuple[RobotSpec, ...]
    obstacles: tuple[Obstacle, ...]
    sensing: SensingSpec
    # The agents' own table, never read here: the agent that uses it validates it.
    controller: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""

    @property
    def n_ticks(self) -> int:
        """Control ticks in the episode (the state is observed once more at its end)."""
        return round(self.duration_s / self.control_period_s)

    @property
    def noise_seed(self) -> int:
        return self.seed if self.sensing.noise_seed is None else self.sensing.noise_seed

    def robot(self, name: str) -> RobotSpec:
        for robot in self.robots:
            if robot.name == name:
                return robot
        raise KeyError(f"no robot {name!r} in scenario {self.name!r}")

    def field_of_view(self, name: str) -> float:
        """The full field-of-view angle of robot ``name`` (rad)."""
        robot = self.robot(name)
        if robot.field_of_view_rad is not None:
            return robot.field_of_view_rad
        return self.sensing.field_of_view_rad[robot.role]

    def placements(self) -> list[RobotPlacement]:
        return [robot.placement() for robot in self.robots]

    @property
    def external_robots(self) -> tuple[str, ...]:
        """The robots the world does not simulate, in the scenario's order."""
        return tuple(robot.name for robot in self.robots if robot.external)

    def simulated(self) -> Scenario:
        """The same scenario with only the robots the world simulates (what its physics
        builds); may hold none."""
        return dataclasses.replace(self, robots=tuple(r for r in self.robots if not r.external))

    def with_seed(self, seed: int) -> Scenario:
        return dataclasses.replace(self, seed=_integer("seed", seed, lo=0))

    def with_duration(self, duration_s: float) -> Scenario:
        return dataclasses.replace(self, duration_s=_number("duration_s", duration_s, positive=True))

    def transformed(self, dx: float, dy: float, dyaw: float) -> Scenario:
        """The same scenario seen from a world frame moved rigidly: every pose rotated by
        ``dyaw`` about the origin, then shifted by (dx, dy). Relative geometry, hence all
        that a robot senses in its own frame, is unchanged."""
        cos, sin = math.cos(dyaw), math.sin(dyaw)

        def moved(x: float, y: float) -> tuple[float, float]:
            return cos * x - sin * y + dx, sin * x + cos * y + dy

        robots = []
        for robot in self.robots:
            x, y = moved(robot.x, robot.y)
            robots.append(dataclasses.replace(robot, x=x, y=y, yaw=wrap_angle(robot.yaw + dyaw)))
        obstacles = []
        for obstacle in self.obstacles:
            x, y = moved(obstacle.x, obstacle.y)
            obstacles.append(dataclasses.replace(obstacle, x=x, y=y, yaw=wrap_angle(obstacle.yaw + dyaw)))
        return dataclasses.replace(self, robots=tuple(robots), obstacles=tuple(obstacles))


def load_scenario(path: str | Path) -> Scenario:
    """The scenario in the TOML file ``path``. Finding a file by name is the launcher's job
    (`deploy`), which knows where the shipped scenarios live."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML ({exc})") from None
    try:
        return scenario_from_mapping(data)
    except ScenarioError as exc:
        raise ScenarioError(f"{path}: {exc}") from None


def scenario_from_mapping(data: Mapping[str, Any]) -> Scenario:
    """A scenario from parsed TOML (a dict); raises `ScenarioError` naming the field."""
    table = _Table(data, "")
    name = table.text("name", MAX_NAME_TEXT)
    if not name:
        raise ScenarioError("name: must not be empty")
    control_period = table.number("control_period_s", default=0.01, positive=True)
    duration = table.number("duration_s", positive=True)
    if duration < control_period:
        raise ScenarioError(f"duration_s: {duration!r} is shorter than one control period ({control_period!r})")
    seed = table.integer("seed", default=0, lo=0)
    capture_radius = table.number("capture_radius_m", positive=True)
    description = table.text("description", 1000, default="")
    robots = tuple(_robot(item) for item in table.tables("robots", MAX_ROBOTS))
    obstacles = tuple(_obstacle(item) for item in table.tables("obstacles", MAX_OBSTACLES, required=False))
    sensing = _sensing(table.sub("sensing", required=False), control_period)
    controller = copy.deepcopy(table.raw_table("controller"))
    table.reject_unknown()

    _check_robots(robots, obstacles, capture_radius)
    return Scenario(name=name, duration_s=duration, seed=seed, capture_radius_m=capture_radius,
                    control_period_s=control_period, robots=robots, obstacles=obstacles, sensing=sensing,
                    controller=controller, description=description)


# --- the tables -------------------------------------------------------------------------


def _robot(table: _Table) -> RobotSpec:
    name = table.name("name")
    role = table.text("role", 16)
    if role not in ROLES:
        raise ScenarioError(f"{table.path('role')}: {role!r} is not one of {', '.join(ROLES)}")
    robot = RobotSpec(
        name=name, role=role, x=table.number("x"), y=table.number("y"), yaw=table.number("yaw", default=0.0),
        field_of_view_rad=table.number("field_of_view_rad", default=None, positive=True, hi=FULL_CIRCLE),
        external=table.boolean("external", default=False))
    table.reject_unknown()
    return robot


def _obstacle(table: _Table) -> Obstacle:
    kind = table.text("kind", 16)
    x, y = table.number("x"), table.number("y")
    yaw = table.number("yaw", default=0.0)
    height = table.number("height", default=DEFAULT_OBSTACLE_HEIGHT, positive=True)
    if kind == "cylinder":
        obstacle = Obstacle("cylinder", x, y, yaw, radius=table.number("radius", positive=True), height=height)
    elif kind == "box":
        obstacle = Obstacle("box", x, y, yaw, half_x=table.number("half_x", positive=True),
                            half_y=table.number("half_y", positive=True), height=height)
    else:
        raise ScenarioError(f"{table.path('kind')}: {kind!r} is not one of cylinder, box")
    table.reject_unknown()  # also catches a box's radius or a cylinder's half_x
    return obstacle


def _sensing(table: _Table | None, control_period: float) -> SensingSpec:
    if table is None:
        return SensingSpec(field_of_view_rad={role: FULL_CIRCLE for role in ROLES}, max_range_m=2.0,
                           line_of_sight_rate_hz=None)
    fov_raw = table.get("field_of_view_rad")
    if fov_raw is None or isinstance(fov_raw, dict):
        per_role = table.sub("field_of_view_rad", required=False)
        fov = {role: (FULL_CIRCLE if per_role is None else
                      per_role.number(role, default=FULL_CIRCLE, positive=True, hi=FULL_CIRCLE)) for role in ROLES}
        if per_role is not None:
            per_role.reject_unknown()
    else:
        value = table.number("field_of_view_rad", positive=True, hi=FULL_CIRCLE)
        fov = {role: value for role in ROLES}
    rate = table.number("line_of_sight_rate_hz", default=None, positive=True)
    if rate is not None and rate * control_period > 1.0 + 1e-9:
        raise ScenarioError(f"sensing.line_of_sight_rate_hz: {rate!r} is faster than the control rate "
                            f"({1.0 / control_period:g} Hz); measurements are taken at ticks")
    sensing = SensingSpec(
        field_of_view_rad=fov,
        max_range_m=table.number("max_range_m", default=2.0, positive=True, hi=1000.0),
        line_of_sight_rate_hz=rate,
        bearing_noise_std_rad=table.number("bearing_noise_std_rad", default=0.0, lo=0.0),
        range_noise_std_m=table.number("range_noise_std_m", default=0.0, lo=0.0),
        noise_seed=table.integer("noise_seed", default=None, lo=0),
    )
    table.reject_unknown()
    return sensing


def _check_robots(robots: tuple[RobotSpec, ...], obstacles: tuple[Obstacle, ...], capture_radius: float) -> None:
    """Names unique; every robot's body clear of the obstacles and of the other bodies, by
    `START_MARGIN_M`; no pursuer already within the capture radius of an evader."""
    body = nao.FOOTPRINT_RADIUS
    seen: set[str] = set()
    for i, robot in enumerate(robots):
        if robot.name in seen:
            raise ScenarioError(f"robots[{i}].name: {robot.name!r} is not unique")
        seen.add(robot.name)
        for j, obstacle in enumerate(obstacles):
            distance = signed_distance(obstacle, robot.x, robot.y)
            if distance < 0.0:
                raise ScenarioError(f"robots[{i}]: starts inside obstacles[{j}]")
            if distance < body + START_MARGIN_M:
                raise ScenarioError(
                    f"robots[{i}]: its body (radius {body:g} m about the torso) starts {distance:.3f} m from "
                    f"obstacles[{j}] (torso to surface); keep at least {body + START_MARGIN_M:.3f} m "
                    f"(the body and a {START_MARGIN_M:g} m margin)")
    for i, a in enumerate(robots):
        for k, b in enumerate(robots[i + 1:], start=i + 1):
            distance = math.hypot(a.x - b.x, a.y - b.y)
            if distance < 2 * body + START_MARGIN_M:
                raise ScenarioError(
                    f"robots[{k}]: its body (radius {body:g} m about the torso) starts {distance:.3f} m from "
                    f"robots[{i}]'s (torso to torso); keep at least {2 * body + START_MARGIN_M:.3f} m "
                    f"(two bodies and a {START_MARGIN_M:g} m margin)")
            if a.role != b.role and distance < capture_radius:
                raise ScenarioError(f"robots: {a.name} and {b.name} start within capture_radius_m "
                                    f"({capture_radius!r}): the episode would end at once")



# --- typed access to a TOML table, with the field path in every error -------------------

_MISSING = object()


class _Table:
    def __init__(self, data: Any, prefix: str) -> None:
        if not isinstance(data, dict):
            raise ScenarioError(f"{prefix or 'scenario'}: expected a table, got {type(data).__name__}")
        self._data = data
        self._prefix = prefix
        self._used: set[str] = set()

    def path(self, key: str) -> str:
        return f"{self._prefix}.{key}" if self._prefix else key

    def get(self, key: str) -> Any:
        return self._data.get(key)

    def _take(self, key: str, default: Any) -> tuple[bool, Any]:
        """(present, value); a missing key without a default is an error."""
        self._used.add(key)
        if key in self._data:
            return True, self._data[key]
        if default is _MISSING:
            raise ScenarioError(f"{self.path(key)}: missing")
        return False, default

    def number(self, key: str, default: Any = _MISSING, *, positive: bool = False,
               lo: float | None = None, hi: float | None = None) -> Any:
        present, value = self._take(key, default)
        return _number(self.path(key), value, positive=positive, lo=lo, hi=hi) if present else value

    def boolean(self, key: str, default: Any = _MISSING) -> Any:
        present, value = self._take(key, default)
        if present and not isinstance(value, bool):
            raise ScenarioError(f"{self.path(key)}: expected true or false, got {type(value).__name__}")
        return value

    def integer(self, key: str, default: Any = _MISSING, *, lo: int | None = None) -> Any:
        present, value = self._take(key, default)
        return _integer(self.path(key), value, lo=lo) if present else value

    def text(self, key: str, max_len: int, default: Any = _MISSING) -> str:
        _, value = self._take(key, default)
        if not isinstance(value, str):
            raise ScenarioError(f"{self.path(key)}: expected a string, got {type(value).__name__}")
        if len(value) > max_len:
            raise ScenarioError(f"{self.path(key)}: longer than {max_len} characters")
        return value

    def name(self, key: str) -> str:
        _, value = self._take(key, _MISSING)
        problem = name_problem(value)
        if problem is not None:
            raise ScenarioError(f"{self.path(key)}: bad name: {problem}")
        return value

    def sub(self, key: str, required: bool = True) -> _Table | None:
        _, value = self._take(key, _MISSING if required else None)
        return None if value is None else _Table(value, self.path(key))

    def raw_table(self, key: str) -> dict[str, Any]:
        _, value = self._take(key, {})
        if not isinstance(value, dict):
            raise ScenarioError(f"{self.path(key)}: expected a table, got {type(value).__name__}")
        return value

    def tables(self, key: str, max_len: int, required: bool = True) -> list[_Table]:
        _, value = self._take(key, _MISSING if required else [])
        if not isinstance(value, list):
            raise ScenarioError(f"{self.path(key)}: expected an array of tables ([[{key}]]), got {type(value).__name__}")
        if required and not value:
            raise ScenarioError(f"{self.path(key)}: must hold at least one entry")
        if len(value) > max_len:
            raise ScenarioError(f"{self.path(key)}: {len(value)} entries, more than {max_len}")
        return [_Table(item, f"{self.path(key)}[{i}]") for i, item in enumerate(value)]

    def reject_unknown(self) -> None:
        unknown = sorted(set(self._data) - self._used)
        if unknown:
            known = ", ".join(sorted(self._used))
            raise ScenarioError(f"{self.path(unknown[0])}: unknown key (known here: {known})")


def _number(path: str, value: Any, *, positive: bool = False, lo: float | None = None,
            hi: float | None = None) -> float:
    # TOML writes 1 and 1.0 differently; both are fine as a float. A bool is not a number.
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{path}: expected a number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise ScenarioError(f"{path}: must be finite, got {value!r}")
    if positive and value <= 0:
        raise ScenarioError(f"{path}: must be positive, got {value!r}")
    if lo is not None and value < lo:
        raise ScenarioError(f"{path}: must be >= {lo:g}, got {value!r}")
    # A little slack above the bound, clamped: 6.2832 written for a full circle means 2π.
    if hi is not None and value > hi + HIGH_BOUND_SLACK:
        raise ScenarioError(f"{path}: must be <= {hi:g}, got {value!r}")
    return min(value, hi) if hi is not None else value


def _integer(path: str, value: Any, *, lo: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f"{path}: expected an integer, got {type(value).__name__}")
    if lo is not None and value < lo:
        raise ScenarioError(f"{path}: must be >= {lo}, got {value}")
    if value > 2**63 - 1:
        raise ScenarioError(f"{path}: too large")
    return value
