"""The walking controller's settings (`robot_agent.walking`): everything below the gait, from
the proprioceptive estimator to the joint targets. One dataclass per concern, each checked
when it is made, the field named as in the TOML (``walking.correction.gain``):

    walking                 WalkingSettings: servo sag compensation, gyro damping, swing
                            foot timing and clearance, where the footstep lies on the sole
    walking.correction      DcmCorrection: the closed loop of the MPC state
    walking.kinematics      KinematicSettings: the pseudoinverse kinematic control
    walking.kinematics.weights   TaskWeights: the task rows' weights
    walking.kinematics.limits    JointLimits: the joint speed and range margins
    walking.estimator       EstimatorSettings: the proprioceptive state estimator

The time steps of the estimator and of the kinematic control are not settings: both run
once per control tick, so they take `mpc.delta` (see `robot_agent.params.ControllerParams`).
Pure data and the standard library only: a robot without pinocchio can read and check a
parameter file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from messages import nao
from robot_agent.params.errors import check


# Ticks: a body that applies commands later than this is not one the plan's references can
# be read ahead for (the MPC's horizon is 50-60 ticks; a step's single support 16-20).
MAX_ACTUATION_DELAY = 5


def _finite(value: float) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)


@dataclass(frozen=True)
class DcmCorrection:
    """The closed loop of the MPC state (see `robot_agent.walking`'s docstring)."""

    gain: float = 0.05  # per tick: fraction of the DCM error handed to the MPC state; 0 = open loop
    bias_time_constant: float = 2.0  # s, of the slow bias removed from the DCM error
    max_correction: float = 0.05  # m, bound on one tick's DCM error after bias removal
    deadband: tuple[float, float] = (0.06, 0.035)  # m, semi-axes along and across the heading

    def __post_init__(self) -> None:
        at = "walking.correction"
        check(0.0 <= self.gain <= 1.0, f"{at}.gain", "must be in [0, 1]")
        check(self.bias_time_constant > 0.0, f"{at}.bias_time_constant", "must be > 0")
        check(self.max_correction > 0.0, f"{at}.max_correction", "must be > 0")
        check(len(self.deadband) == 2 and all(_finite(d) and d > 0.0 for d in self.deadband), f"{at}.deadband",
              "must be two lengths > 0")


@dataclass(frozen=True)
class TaskWeights:
    """Relative weights of the kinematic task rows (errors in m and rad). The support foot
    dominates by four orders of magnitude so it acts as a constraint; the CoM and the swing
    foot follow; torso tilt matters more than torso heading, which is the freedom the
    coupled hip yaw-pitch takes away; the posture only settles arms and head."""

    support_foot: float = 1000.0
    swing_foot: float = 100.0
    com: float = 100.0
    torso_tilt: float = 10.0
    torso_yaw: float = 1.0
    posture: float = 0.1

    def __post_init__(self) -> None:
        for name in ("support_foot", "swing_foot", "com", "torso_tilt", "torso_yaw", "posture"):
            value = getattr(self, name)
            check(_finite(value) and value >= 0.0, f"walking.kinematics.weights.{name}", "must be finite and >= 0")


@dataclass(frozen=True)
class JointLimits:
    """How close to its limits a command may take a joint (`robot_agent.kinematics.limits`)."""

    speed_fraction: float = 1.0  # of the no-load speed that a command may ask for
    position_margin: float = 1e-4  # rad kept clear of each end of the range

    def __post_init__(self) -> None:
        at = "walking.kinematics.limits"
        check(0.0 < self.speed_fraction <= 1.0, f"{at}.speed_fraction", "must be in (0, 1]")
        check(self.position_margin >= 0.0, f"{at}.position_margin", "must be >= 0")


@dataclass(frozen=True)
class KinematicSettings:
    """The pseudoinverse kinematic control (`robot_agent.kinematics.controller`)."""

    substeps: int = 1  # linearised steps per control tick
    gain: float = 50.0  # 1/s, K of the error feedback
    damping: float = 1e-3  # λ on |u|^2
    weights: TaskWeights = field(default_factory=TaskWeights)
    limits: JointLimits = field(default_factory=JointLimits)

    def __post_init__(self) -> None:
        at = "walking.kinematics"
        check(isinstance(self.substeps, int) and self.substeps >= 1, f"{at}.substeps", "must be an integer >= 1")
        check(_finite(self.gain) and self.gain >= 0.0, f"{at}.gain", "must be >= 0")
        check(_finite(self.damping) and self.damping > 0.0, f"{at}.damping", "must be > 0")

    def check_period(self, dt: float) -> None:
        """The error feedback over one control tick of ``dt`` s: beyond K·dt = 2 the
        discrete feedback itself diverges; 1 is already deadbeat."""
        check(self.gain * dt / self.substeps <= 1.0, "walking.kinematics.gain",
              f"gain * mpc.delta / substeps must be <= 1 (here {self.gain * dt / self.substeps:g})")


@dataclass(frozen=True)
class EstimatorSettings:
    """The proprioceptive state estimator (`robot_agent.estimator`)."""

    tilt_time_constant: float = 0.5  # s, IMU correction of the kinematic tilt; 0: IMU only
    contact_force: float = 5.0  # N on a foot's four FSRs for it to count as in contact (~10 % of weight)
    detect_support: bool = True  # switch support from the FSRs when no switch is announced
    switch_fraction: float = 0.8  # of the total load the other foot must carry to become support
    com_noise: float = 1e-3  # m, standard deviation of the kinematic CoM
    com_acceleration_noise: float = 1.0  # m/s², how far the CoM strays from the LIP per second

    def __post_init__(self) -> None:
        at = "walking.estimator"
        for name in ("contact_force", "com_noise", "com_acceleration_noise"):
            value = getattr(self, name)
            check(_finite(value) and value > 0.0, f"{at}.{name}", "must be > 0")
        check(self.tilt_time_constant >= 0.0, f"{at}.tilt_time_constant", "must be >= 0")
        check(0.5 < self.switch_fraction <= 1.0, f"{at}.switch_fraction", "must be in (0.5, 1]")


@dataclass(frozen=True)
class WalkingSettings:
    correction: DcmCorrection = field(default_factory=DcmCorrection)
    kinematics: KinematicSettings = field(default_factory=KinematicSettings)
    # The gait timeline announces every support switch, so the FSRs need not detect them.
    estimator: EstimatorSettings = field(default_factory=lambda: EstimatorSettings(detect_support=False))
    # From the measured CoM to the MPC's (height h, midway between the feet) over this time.
    height_ramp: float = 0.5  # s
    # Servo sag compensation (see `robot_agent.compliance`): scale (0: off) and the time
    # constant of the low-pass on the measured foot forces that share the load.
    compliance: float = 1.0
    compliance_time_constant: float = 0.02  # s
    # The gait's swing sample is for the end of the tick; the kinematic controller reads its
    # references as of the start of the tick and commands the end-of-tick configuration one
    # tick ahead of them. swing_lead (ticks, 0..1) is how far ahead of the timeline the
    # commanded swing foot runs: 1 leaves the gait's sample as it is.
    swing_lead: float = 0.0
    # Extra lift of the swing foot over the single support, reached in its first tenth and
    # dropped at touchdown: what the loaded support sole sinks into the floor plus what the
    # swing leg's servos trail, so that the foot does not graze the floor in the last ticks
    # (where the gait's profile is below a millimetre) and lands at the end of the swing.
    # 1.5 mm was enough for the world's body; a body one tick late (LoLA's) grazed the floor
    # in the second-to-last tick of 5 % of single support at 10 ms with it, and in none
    # with 2.5 mm (the world's walks are unchanged by it).
    swing_clearance: float = 0.0025  # m
    # Where the gait's footsteps are on the sole: this far ahead of the sole frame (the point
    # below the ankle). The MPC keeps its ZMP in a ±1 cm box about the footstep; the sole
    # reaches 10 cm ahead of the ankle and 5 cm behind it, so a footstep at the ankle leaves
    # the box 4 cm from the heel, and the ZMP excursions the LIP does not model (the swing
    # leg's reaction, 2-5 cm here) put the CoP on the heel when walking backwards.
    sole_offset: float = 0.025  # m: the sole's centre
    # Ankle roll and pitch targets of the feet on the floor += gain · torso roll / pitch rate.
    gyro_feedback: tuple[float, float] = (0.05, 0.03)  # s
    # Ankle roll and pitch targets of the feet on the floor += gain · (measured − commanded)
    # torso roll / pitch (the IMU's angles against the kinematic controller's torso): a
    # proportional term beside the gyro's rate term. After a 10 N side push a stiff body
    # settles into a lateral rocking (the CoP on the sole's outer edge every step, the torso
    # rolling ±2°) that the DCM deadband does not see; the roll term breaks it (MuJoCo, 8 s
    # walks pushed at 4 s, CoP inside the sole in single support: 10 N to the left 0.86 →
    # 0.97 without delay, 0.40 → 0.93 one tick late, 0.97 with the swing clearance above).
    # Roll only: no pitch term was found to help the fore-aft pushes.
    tilt_feedback: tuple[float, float] = (-0.5, 0.0)  # 1 (rad per rad)
    # The tilt error's slow part (a low-pass over this time, from the error at the start,
    # when the robot stands) is taken out first: a biased IMU (a real one's angles are off
    # by a few mrad) must not become a steady ankle offset. In lola-sim with its IMU angle
    # bias (5 mrad std) the unfiltered term put the CoP on the sole's edge at about 4 % of
    # the lift-offs (one foot, CoP inside 0.952 → 0.988 with the filter, 0.991 with an
    # unbiased IMU). Over 2 s the filter also took away the lean after a side push that the
    # term is for (10 N to the left: 0.78); over 10 s it does not (0.96).
    tilt_bias_time_constant: float = 10.0  # s
    # Control ticks between the tick a command answers and the one from which the body
    # applies it: 0 for the world's bodies (the command of tick k drives the step from k to
    # k+1), 1 on LoLA (an actuator packet is in force from the next cycle on). The
    # references (CoM, swing foot, ZMP of the compensation) are read that many ticks further
    # along the plan, so that they are the plan's when the command acts.
    actuation_delay: int = 0  # ticks

    def __post_init__(self) -> None:
        check(_finite(self.tilt_bias_time_constant) and self.tilt_bias_time_constant > 0.0,
              "walking.tilt_bias_time_constant", "must be > 0")
        for name in ("height_ramp", "compliance", "compliance_time_constant", "swing_clearance"):
            value = getattr(self, name)
            check(_finite(value) and value >= 0.0, f"walking.{name}", "must be finite and >= 0")
        check(0.0 <= self.swing_lead <= 1.0, "walking.swing_lead", "must be in [0, 1]")
        check(-nao.SOLE_BACK <= self.sole_offset <= nao.SOLE_FRONT, "walking.sole_offset",
              f"must lie on the sole, in [-{nao.SOLE_BACK}, {nao.SOLE_FRONT}] m from the sole frame")
        check(len(self.gyro_feedback) == 2 and all(_finite(g) and g >= 0.0 for g in self.gyro_feedback),
              "walking.gyro_feedback", "must be two gains >= 0")
        check(len(self.tilt_feedback) == 2 and all(_finite(g) for g in self.tilt_feedback),
              "walking.tilt_feedback", "must be two finite gains")
        check(isinstance(self.actuation_delay, int) and not isinstance(self.actuation_delay, bool)
              and 0 <= self.actuation_delay <= MAX_ACTUATION_DELAY, "walking.actuation_delay",
              f"must be a whole number of ticks in [0, {MAX_ACTUATION_DELAY}]")


__all__ = ["MAX_ACTUATION_DELAY", "DcmCorrection", "EstimatorSettings", "JointLimits", "KinematicSettings", "TaskWeights", "WalkingSettings"]
