"""High-level velocity generation: the unicycle feedback laws (1)-(2), Section III.

Everything is expressed in the robot's own moving frame (x sagittal, y coronal), where
the robot's heading θ is 0 by definition, so (2) becomes ω = k·θdes with θdes the desired
direction measured from the robot's sagittal axis:

- pursuer: v = +v̄, θdes = θaim, the bearing of the line of sight to the evader;
- evader:  v = −v̄ (it walks backwards, keeping the pursuer in view) and
  θdes = θeva = θaim − π/2, where θaim, the direction from the pursuer to the evader,
  is the bearing to the pursuer plus π. The evader stays idle (v = ω = 0) until the
  pursuer enters its safety area (assumptions A1-A2).

The side of the evasion is the paper's, θaim − π/2, unless an obstacle stands in the way
(`VelocityParams.evasion_side = "away"`, the default): the evader then takes θaim + π/2
while the side it has would walk it (backwards: towards θeva + π) within
`evasion_switch_angle` of the closest obstacle point, nearer than `evasion_obstacle_range`,
and the other side would not. Both sides keep the pursuer abeam, which is what (1)-(2) are
for; the two motions are opposite, so after a switch the other side is as far from the
obstacle as the first was near, and only a change of that much in the geometry switches
back (no dithering). With no obstacle near it never switches.

With `"away"` the evader also keeps a margin from the pursuer: nearer than `flee_distance`
it turns its way from abeam towards straight away from the pursuer, θeva = θaim −
side·(π/2 + β), β growing linearly from 0 at `flee_distance` to `flee_max_angle` at
`flee_full_distance` and nearer. Abeam, as on the open-field cycle, the distance is
neutral: whatever turns the evader's way aside (the footsteps going round an obstacle, a
change of side) is lost to the pursuer, and the cycle gives it back only slowly; a way
turned away from the pursuer opens the distance. β stops short of π/2: straight away the
two robots run in a line, the pursuer right behind at a constant distance, an equilibrium
that carries the evader out of the field; with a third of abeam kept (π/3), the line of
sight keeps turning and the robots return to the cycle. The
open-field cycle keeps the robots 0.87 m (lip) to 0.90 m (unicycle) apart and its start no
nearer than 0.71 m, so `flee_distance` below that leaves the open field the paper's.
`evasion_side = "paper"` is the paper's law exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

from messages.angles import wrap_angle
from messages.telemetry import ROLES
from robot_agent.params import VelocityParams

if TYPE_CHECKING:
    from robot_agent.footsteps import ObstacleSighting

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
    """Laws (1)-(2) for one role. Holds the evader's trigger latch and its side."""

    def __init__(self, role: Role, params: VelocityParams) -> None:
        if role not in ROLES:
            raise ValueError(f"role: expected one of {ROLES}, got {role!r}")
        params.validate()
        self.role = role
        self.params = params
        self.evading = False
        self.side = 1.0  # the evader's: θeva = θaim − side·π/2; the paper's is +1

    def desired_direction(self, los: LineOfSight, obstacle: ObstacleSighting | None = None) -> float:
        """θdes in the robot's frame."""
        if self.role == "pursuer":
            return wrap_angle(los.bearing)
        theta_aim = los.bearing + math.pi
        turn = math.pi / 2.0 + self.flee_angle(los.range)  # π/2 abeam, π facing the pursuer
        self._choose_side(theta_aim, turn, obstacle)
        return wrap_angle(theta_aim - self.side * turn)

    def flee_angle(self, distance: float | None) -> float:
        """β: how far the evader turns its way from abeam towards straight away from the
        pursuer at this distance (0 with the paper's law, or without a range)."""
        p = self.params
        if p.evasion_side == "paper" or distance is None or distance >= p.flee_distance:
            return 0.0
        share = (p.flee_distance - distance) / (p.flee_distance - p.flee_full_distance)
        return p.flee_max_angle * min(1.0, share)

    def _choose_side(self, theta_aim: float, turn: float, obstacle: ObstacleSighting | None) -> None:
        p = self.params
        if p.evasion_side == "paper" or obstacle is None or obstacle.distance > p.evasion_obstacle_range:
            return
        def blocked(side: float) -> bool:
            motion = theta_aim - side * turn + math.pi  # walking backwards
            return math.cos(motion - obstacle.bearing) > math.cos(p.evasion_switch_angle)

        if blocked(self.side) and not blocked(-self.side):
            self.side = -self.side

    def update(self, los: LineOfSight | None, obstacle: ObstacleSighting | None = None) -> VelocityCommand:
        """One evaluation of (1)-(2), ``obstacle`` the closest one sensed (for the evader's
        side). Without a line of sight the robot keeps its last trigger state but steers
        straight: no measurement, no steering."""
        p = self.params
        if self.role == "evader":
            self._update_trigger(los)
            if not self.evading:
                return VelocityCommand(0.0, 0.0, 0.0, False)
        if los is None:
            v = p.v_bar if self.role == "pursuer" else -p.v_bar
            return VelocityCommand(v, 0.0, 0.0, self.evading)
        error = self.desired_direction(los, obstacle)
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
