"""High-level velocity generation: the unicycle feedback laws (1)-(2), Section III.

Everything is expressed in the robot's own moving frame (x sagittal, y coronal), where
the robot's heading θ is 0 by definition, so (2) becomes ω = k·θdes with θdes the desired
direction measured from the robot's sagittal axis:

- pursuer: v = +v̄, θdes = θaim, the bearing of the line of sight to the evader;
- evader:  v = −v̄ (it walks backwards, keeping the pursuer in view) and
  θdes = θeva = θaim − π/2, where θaim, the direction from the pursuer to the evader,
  is the bearing to the pursuer plus π. The evader stays idle (v = ω = 0) until the
  pursuer enters its safety area (assumptions A1-A2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from messages.angles import wrap_angle
from messages.telemetry import ROLES
from robot_agent.params import VelocityParams

Role = Literal["pursuer", "evader"]  # one of ROLES


@dataclass(frozen=True)
class LineOfSight:
    """The other robot as this robot senses it (A2), in this robot's frame."""

    bearing: float  # rad, direction of the other robot from the sagittal axis
    range: float | None = None  # m; only the evader measures it


@dataclass(frozen=True)
class VelocityCommand:
    v: float  # m/s, signed driving velocity (negative: walking backwards)
    omega: float  # rad/s
    heading_error: float  # rad, θdes − θ, wrapped
    evading: bool  # evader only: the safety area has been entered


class VelocityLaw:
    """Laws (1)-(2) for one role. Holds only the evader's trigger latch."""

    def __init__(self, role: Role, params: VelocityParams) -> None:
        if role not in ROLES:
            raise ValueError(f"role: expected one of {ROLES}, got {role!r}")
        params.validate()
        self.role = role
        self.params = params
        self.evading = False

    def desired_direction(self, los: LineOfSight) -> float:
        """θdes in the robot's frame."""
        if self.role == "pursuer":
            return wrap_angle(los.bearing)
        theta_aim = los.bearing + math.pi
        return wrap_angle(theta_aim - math.pi / 2.0)

    def update(self, los: LineOfSight | None) -> VelocityCommand:
        """One evaluation of (1)-(2). Without a line of sight the robot keeps its last
        trigger state but steers straight: no measurement, no steering."""
        p = self.params
        if self.role == "evader":
            self._update_trigger(los)
            if not self.evading:
                return VelocityCommand(0.0, 0.0, 0.0, False)
        if los is None:
            v = p.v_bar if self.role == "pursuer" else -p.v_bar
            return VelocityCommand(v, 0.0, 0.0, self.evading)
        error = self.desired_direction(los)
        omega = max(-p.omega_max, min(p.omega_max, p.k * error))
        v = p.v_bar if self.role == "pursuer" else -p.v_bar
        return VelocityCommand(v, omega, error, self.evading)

    def _update_trigger(self, los: LineOfSight | None) -> None:
        if los is None or los.range is None:
            return
        if not self.evading and los.range < self.params.safety_radius:
            self.evading = True
        elif self.evading and los.range > self.params.release_radius:
            self.evading = False
