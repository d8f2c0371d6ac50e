"""The gait core's parameters (the paper's Fig. 2 down to the swing foot), with the paper's
Section V values as defaults: laws (1)-(2), the footstep QP (3), the IS-MPC (4)-(9) and
the swing foot. Values the paper leaves open (CoM height, obstacle safety distance λ,
swing height, the evader's safety-area radius, solver settings) have defaults chosen for
a NAO and say so.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

from messages import nao
from robot_agent.params.errors import check

STABILITY_TAILS = ("truncated", "periodic", "anticipative", "none")
Tail = Literal["truncated", "periodic", "anticipative", "none"]


EVASION_SIDES = ("paper", "away")
EvasionSide = Literal["paper", "away"]
AVOIDANCE_SIDES = ("paper", "goal")
AvoidanceSide = Literal["paper", "goal"]


@dataclass(frozen=True)
class VelocityParams:
    """Unicycle laws (1)-(2) and the evader's trigger (assumptions A1-A2)."""

    v_bar: float = 0.1  # m/s, driving speed magnitude (Section V)
    k: float = 0.2  # 1/s, heading gain of (2) (Section V)
    safety_radius: float = 1.0  # m, evader starts evading when the pursuer is closer (open in the paper)
    release_radius: float = math.inf  # m, evader goes idle again beyond this; inf latches evasion
    omega_max: float = 1.0  # rad/s, clamp on (2) so a large bearing error cannot ask for a spin
    # The evader's side, θeva = θaim ∓ π/2 (robot_agent/velocity.py): "paper" always takes
    # θaim − π/2; "away" takes the other side while the one it has would walk it within
    # evasion_switch_angle of an obstacle closer than evasion_obstacle_range.
    evasion_side: EvasionSide = "away"
    evasion_obstacle_range: float = 0.8  # m
    evasion_switch_angle: float = math.pi / 3  # rad
    # "away" only: nearer the pursuer than flee_distance the evader turns its way from abeam
    # towards straight away from it, by flee_max_angle at flee_full_distance and nearer (the
    # open-field cycle keeps 0.87-0.9 m, its start 0.71 m; capture is at 0.35 m).
    flee_distance: float = 0.7  # m
    flee_full_distance: float = 0.5  # m
    flee_max_angle: float = math.pi / 3  # rad; < π/2 so that the pursuer is never right behind

    def validate(self) -> None:
        check(self.v_bar >= 0.0, "velocity.v_bar", "must be >= 0")
        check(self.k > 0.0, "velocity.k", "must be > 0")
        check(self.safety_radius > 0.0, "velocity.safety_radius", "must be > 0")
        check(self.release_radius >= self.safety_radius, "velocity.release_radius", "must be >= safety_radius")
        check(self.omega_max > 0.0, "velocity.omega_max", "must be > 0")
        check(self.evasion_side in EVASION_SIDES, "velocity.evasion_side", f"must be one of {', '.join(EVASION_SIDES)}")
        check(self.evasion_obstacle_range > 0.0, "velocity.evasion_obstacle_range", "must be > 0")
        check(0.0 < self.evasion_switch_angle < math.pi / 2, "velocity.evasion_switch_angle", "must be in (0, π/2)")
        check(self.flee_full_distance > 0.0, "velocity.flee_full_distance", "must be > 0")
        check(self.flee_distance > self.flee_full_distance, "velocity.flee_distance", "must be > flee_full_distance")
        check(0.0 <= self.flee_max_angle < math.pi / 2, "velocity.flee_max_angle", "must be in [0, π/2)")


@dataclass(frozen=True)
class FootstepParams:
    """Footstep orientation QP (3)."""

    k_obs: float = 0.05  # weight of the obstacle term (Section V)
    theta_max: float = math.pi / 16  # rad, bound on |θj − θj−1| (Section V)
    # Shape of w(θobs): 1 within ±flat_half_angle of the robot's walking direction, then a
    # cosine taper to 0 at ±zero_half_angle (the edge of the front/back half-plane).
    weight_flat_half_angle: float = math.pi / 6
    weight_zero_half_angle: float = math.pi / 2
    min_obstacle_distance: float = 0.02  # m, floor on d in kobs/d² so the weight stays finite
    # Which tangent θavo = θobs ∓ π/2 the obstacle term of (3) turns to (robot_agent/footsteps.py):
    # "paper", by the sign of θobs; "goal", the one nearer the direction (1)-(2) ask for,
    # kept until the other is nearer by avoidance_side_margin.
    avoidance_side: AvoidanceSide = "goal"
    avoidance_side_margin: float = 0.3  # rad

    def validate(self) -> None:
        check(self.k_obs >= 0.0, "footsteps.k_obs", "must be >= 0")
        check(0.0 < self.theta_max <= math.pi / 2, "footsteps.theta_max", "must be in (0, π/2]")
        check(
            0.0 <= self.weight_flat_half_angle < self.weight_zero_half_angle <= math.pi,
            "footsteps.weight_flat_half_angle",
            "must satisfy 0 <= flat < zero_half_angle <= π",
        )
        check(self.min_obstacle_distance > 0.0, "footsteps.min_obstacle_distance", "must be > 0")
        check(self.avoidance_side in AVOIDANCE_SIDES, "footsteps.avoidance_side",
              f"must be one of {', '.join(AVOIDANCE_SIDES)}")
        check(0.0 <= self.avoidance_side_margin < math.pi, "footsteps.avoidance_side_margin", "must be in [0, π)")


@dataclass(frozen=True)
class MpcParams:
    """IS-MPC (4)-(9) and the gait timing."""

    k_vel_x: float = 10.0  # weight of the sagittal velocity term of (5) (Section V)
    k_vel_y: float = 10.0  # weight of the coronal velocity term of (5) (Section V)
    delta: float = 0.01  # s, control sampling δ (Section V)
    horizon: float = 0.6  # s, prediction horizon Th (Section V)
    single_support: float = 0.2  # s (Section V)
    double_support: float = 0.1  # s (Section V)
    start_double_support: float = 0.3  # s, first weight shift from standing (open in the paper)
    # s, the ZMP velocity is held over blocks this long (ismpc.blocking): five times fewer
    # ZMP variables than samples. Must divide the support durations; = delta is the paper's
    # problem exactly (one ZMP velocity per sample).
    zmp_block: float = 0.05
    zmp_box_x: float = 0.02  # m, x_z^max of (6) (Section V); the ZMP stays within ±x_z^max/2
    zmp_box_y: float = 0.02  # m, y_z^max of (6) (Section V)
    step_width: float = nao.STEP_WIDTH  # m, L of (8) (Section V)
    footstep_box_x: float = 0.05  # m, x_f^max of (8) (Section V)
    footstep_box_y: float = 0.025  # m, y_f^max of (8) (Section V)
    # (8) printed literally allows ±x_f^max/2 = ±0.025 m per step, i.e. at most 0.083 m/s with
    # 0.3 s steps: below the paper's own v̄ = 0.1 m/s. We read x_f^max, y_f^max as half-extents
    # by default; set this to true for the literal reading (and a slower robot).
    footstep_box_halved: bool = False
    com_height: float = nao.COM_HEIGHT  # m, h of (4); NAO with bent knees (open in the paper)
    gravity: float = nao.GRAVITY  # m/s²
    obstacle_safety: float = 0.15  # m, λ of (9): sole front (0.10 m) plus a margin (open)
    tail: Tail = "truncated"  # stability constraint (7): the paper's truncated tail by default
    preview_steps: int = 3  # footsteps beyond the horizon used by the anticipative tail
    footstep_regularization: float = 1e-3  # pulls footsteps not fixed by (5) to nominal ones
    fallback_weight: float = 1e6  # weight of (7) and (9) when a tick's QP is infeasible
    solver_eps: float = 1e-3  # OSQP absolute and relative tolerance (m, m/s scale)
    solver_rho: float = 1.0  # OSQP ADMM step size, fixed
    solver_max_iter: int = 150  # per attempt: caps a hard tick's solve, so that it stays within the 10 ms tick
    solver_inexact_tolerance: float = 3e-3  # m, largest constraint violation of an early-stopped iterate

    @property
    def n_samples(self) -> int:
        """N = Th / δ."""
        return int(round(self.horizon / self.delta))

    @property
    def block_samples(self) -> int:
        return int(round(self.zmp_block / self.delta))

    @property
    def step_duration(self) -> float:
        return self.single_support + self.double_support

    @property
    def n_footsteps(self) -> int:
        """M = ceil(Th / Ts): footsteps landing inside the horizon."""
        return int(math.ceil(self.horizon / self.step_duration - 1e-9))

    @property
    def eta(self) -> float:
        return math.sqrt(self.gravity / self.com_height)

    def ticks(self, seconds: float) -> int:
        return int(round(seconds / self.delta))

    def at_period(self, period: float) -> MpcParams:
        """These parameters for a controller that ticks every ``period`` s: the MPC samples at
        δ = period and the gait's durations become whole ticks. This is the one place where
        the gait timing follows the body's period (the MPC is not resampled).

        A ZMP block is the nearest whole number of ticks to ``zmp_block``; single support,
        double support and the first weight shift are each the nearest whole number of
        blocks (at least one), so that every support phase starts on a knot; the horizon is
        the fewest whole blocks that last at least ``horizon``. At the paper's 10 ms this
        changes nothing (blocks of 5 ticks; 20 + 10 ticks a step; 0.6 s). At a NAO's 12 ms
        (LoLA's cycle): blocks of 4 ticks (48 ms), 16 + 8 ticks a step (0.192 + 0.096 s
        instead of 0.2 + 0.1), a first shift of 24 ticks (0.288 s) and a horizon of 13
        blocks (0.624 s). Not 12 blocks (0.576 s, two steps exactly): with it, every stop
        made the MPC's QP infeasible for most of the last step (19 fallbacks per stop in
        MuJoCo, none with 13 blocks)."""
        check(isinstance(period, (int, float)) and math.isfinite(period) and period > 0.0, "control period",
              f"must be a number > 0, got {period!r}")
        block = max(1, round(self.zmp_block / period))

        def whole_blocks(seconds: float) -> float:
            return max(1, round(seconds / (block * period))) * block * period

        horizon_blocks = max(1, math.ceil(self.horizon / (block * period) - 1e-9))
        return dataclasses.replace(
            self, delta=float(period), zmp_block=block * period, single_support=whole_blocks(self.single_support),
            double_support=whole_blocks(self.double_support),
            start_double_support=whole_blocks(self.start_double_support), horizon=horizon_blocks * block * period)

    def validate(self) -> None:
        for name in ("k_vel_x", "k_vel_y", "footstep_regularization"):
            check(getattr(self, name) >= 0.0, f"mpc.{name}", "must be >= 0")
        for name in (
            "delta", "horizon", "single_support", "double_support", "start_double_support", "zmp_block",
            "zmp_box_x", "zmp_box_y", "step_width", "footstep_box_x", "footstep_box_y",
            "com_height", "gravity", "obstacle_safety", "fallback_weight", "solver_eps", "solver_rho",
            "solver_inexact_tolerance",
        ):
            check(getattr(self, name) > 0.0, f"mpc.{name}", "must be > 0")
        check(self.tail in STABILITY_TAILS, "mpc.tail", f"must be one of {STABILITY_TAILS}")
        for name in ("horizon", "single_support", "double_support", "start_double_support"):
            ratio = getattr(self, name) / self.delta
            check(abs(ratio - round(ratio)) < 1e-6, f"mpc.{name}", "must be a multiple of delta")
        check(self.n_samples >= 2, "mpc.horizon", "must hold at least two samples")
        ratio = self.zmp_block / self.delta
        check(abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1, "mpc.zmp_block", "must be a multiple of delta")
        for name in ("single_support", "double_support", "start_double_support"):
            check(self.ticks(getattr(self, name)) % self.block_samples == 0, "mpc.zmp_block",
                   f"must divide mpc.{name} ({getattr(self, name)} s), so that support phases start on knots")
        check(self.preview_steps >= 0, "mpc.preview_steps", "must be >= 0")
        check(self.solver_max_iter > 0, "mpc.solver_max_iter", "must be > 0")


@dataclass(frozen=True)
class SwingParams:
    """Swing-foot trajectory."""

    height: float = 0.02  # m, apex of the swing foot above the floor (NAO walks lift 8-20 mm)

    def validate(self) -> None:
        check(self.height >= 0.0, "swing.height", "must be >= 0")
