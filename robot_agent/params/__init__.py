"""The controller's one parameter set: the gait core's (`gait`: the paper's Section V values
as defaults) and the walking controller's below it (`walking`). Every parameter can be
overridden from a TOML file (`pursuit agent --params FILE`, `pursuit gait|walk --params
FILE`, or a scenario's `[controller]` table) whose tables mirror the dataclasses; a file
names only what it changes:

    [velocity]                      # laws (1)-(2): VelocityParams
    v_bar = 0.08
    [footsteps]                     # footstep QP (3): FootstepParams
    k_obs = 0.05
    [mpc]                           # IS-MPC (4)-(9), gait timing: MpcParams
    tail = "anticipative"
    [swing]                         # swing foot: SwingParams
    height = 0.02

    [walking]                       # the walking controller: WalkingSettings
    sole_offset = 0.025
    actuation_delay = 1             # ticks: a NAO through LoLA
    gyro_feedback = [0.05, 0.03]    # a tuple is a TOML array
    [walking.correction]            # DcmCorrection
    gain = 0.05
    [walking.kinematics]            # KinematicSettings
    gain = 50.0
    [walking.kinematics.weights]    # TaskWeights
    com = 100.0
    [walking.kinematics.limits]     # JointLimits
    speed_fraction = 1.0
    [walking.estimator]             # EstimatorSettings
    tilt_time_constant = 0.5

(Inline tables work as well: ``walking = { correction = { gain = 0.0 } }``.) Unknown tables
or keys, wrong types and out-of-range values raise `ParamsError` naming the file and the
field (``controller.toml: walking.correction.gain: must be in [0, 1]``), so a typo never
silently falls back to a default. The control period is `mpc.delta`; the estimator and
the kinematic control step at it (there is no second time step to set).

A body's period. The gait timing follows the period of the body the controller drives, in
one place: `ControllerParams.at_period(period)` (`MpcParams.at_period`) makes δ the period
and rounds the ZMP blocks, the support durations and the horizon to whole ticks and blocks;
the agent applies it with its `--control-period` after reading the file, so a file written
for the world's 10 ms drives a NAO's 12 ms as well. The body's actuation delay is
`walking.actuation_delay` (ticks).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robot_agent.params.errors import ParamsError, check
from robot_agent.params.gait import STABILITY_TAILS, FootstepParams, MpcParams, SwingParams, Tail, VelocityParams
from robot_agent.params.walking import (DcmCorrection, EstimatorSettings, JointLimits, KinematicSettings, TaskWeights,
                                        WalkingSettings)


@dataclass(frozen=True)
class ControllerParams:
    velocity: VelocityParams = field(default_factory=VelocityParams)
    footsteps: FootstepParams = field(default_factory=FootstepParams)
    mpc: MpcParams = field(default_factory=MpcParams)
    swing: SwingParams = field(default_factory=SwingParams)
    walking: WalkingSettings = field(default_factory=WalkingSettings)  # checks itself when made

    def __post_init__(self) -> None:
        for section in (self.velocity, self.footsteps, self.mpc, self.swing):
            section.validate()
        self.walking.kinematics.check_period(self.mpc.delta)
        check(self.walking.actuation_delay < self.mpc.n_samples, "walking.actuation_delay",
              f"must be shorter than the MPC's horizon ({self.mpc.n_samples} ticks)")

    @classmethod
    def from_mapping(cls, data: dict[str, Any], source: str = "parameters") -> ControllerParams:
        """Defaults overridden by `data` ({section: {key: value}}, as TOML parses)."""
        return cls().with_overrides(data, source)

    def at_period(self, period: float) -> ControllerParams:
        """The same controller for a body that ticks every ``period`` s: the gait timing in
        whole ticks of it (`MpcParams.at_period`); the identity at the paper's 10 ms."""
        return dataclasses.replace(self, mpc=self.mpc.at_period(period))

    def with_actuation_delay(self, ticks: int) -> ControllerParams:
        """The same controller for a body that applies its commands ``ticks`` ticks late."""
        return dataclasses.replace(self, walking=dataclasses.replace(self.walking, actuation_delay=ticks))

    @classmethod
    def from_toml(cls, path: str | Path) -> ControllerParams:
        """Defaults overridden by the TOML file ``path``."""
        return cls().with_toml(path)

    def with_toml(self, path: str | Path) -> ControllerParams:
        """These parameters overridden by the TOML file ``path``."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except OSError as exc:
            raise ParamsError(f"{path}: cannot read ({exc.strerror})") from exc
        except tomllib.TOMLDecodeError as exc:
            raise ParamsError(f"{path}: not valid TOML ({exc})") from exc
        return self.with_overrides(data, str(path))

    def with_overrides(self, data: dict[str, Any], source: str = "parameters") -> ControllerParams:
        """These parameters with `data`'s values instead; errors name ``source`` (a file)."""
        try:
            return _override(self, data, "")
        except ParamsError as exc:
            raise ParamsError(f"{source}: {exc}") from None


def _override(current: Any, values: Any, path: str) -> Any:
    """The dataclass ``current`` with the entries of the table ``values`` (at ``path``, "" at
    the top) put in: a nested dataclass from a nested table, anything else coerced to its
    field's type; made anew, so that its own checks run."""
    table = f"[{path}]" if path else "the parameters"
    if not isinstance(values, dict):
        raise ParamsError(f"{table} must be a table")
    hints = typing.get_type_hints(type(current))
    known = {f.name for f in dataclasses.fields(current)}
    changes = {}
    for key, value in values.items():
        name = f"{path}.{key}" if path else key
        if key not in known:
            if not path:
                raise ParamsError(f"unknown section [{key}] (known: {', '.join(sorted(known))})")
            raise ParamsError(f"{name}: unknown parameter (known: {', '.join(sorted(known))})")
        hint = hints[key]
        if dataclasses.is_dataclass(hint):
            changes[key] = _override(getattr(current, key), value, name)
        else:
            changes[key] = _coerce(value, hint, name)
    return dataclasses.replace(current, **changes)


def _coerce(value: Any, hint: Any, name: str) -> Any:
    if hint is bool:
        if not isinstance(value, bool):
            raise ParamsError(f"{name}: expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParamsError(f"{name}: expected an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParamsError(f"{name}: expected a number, got {value!r}")
        value = float(value)
        if math.isnan(value):
            raise ParamsError(f"{name}: expected a number, got NaN")
        return value
    if typing.get_origin(hint) is tuple:  # a fixed-length tuple: a TOML array
        items = typing.get_args(hint)
        if not isinstance(value, list) or len(value) != len(items):
            raise ParamsError(f"{name}: expected an array of {len(items)}, got {value!r}")
        return tuple(_coerce(item, kind, f"{name}[{i}]") for i, (item, kind) in enumerate(zip(value, items)))
    choices = typing.get_args(hint)
    if typing.get_origin(hint) is typing.Literal:
        if value not in choices:
            raise ParamsError(f"{name}: expected one of {choices}, got {value!r}")
        return value
    raise ParamsError(f"{name}: unsupported parameter type")  # pragma: no cover - a coding error


__all__ = [
    "ControllerParams", "DcmCorrection", "EstimatorSettings", "FootstepParams", "JointLimits", "KinematicSettings",
    "MpcParams", "ParamsError", "STABILITY_TAILS", "SwingParams", "TaskWeights", "Tail", "VelocityParams",
    "WalkingSettings",
]
