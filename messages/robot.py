"""The NAO H25's joints as every array on the wire orders them.

The order is LoLA's (the real robot's low-level interface) without the two hands, which
our model omits. LoLA has no RHipYawPitch: on a NAO the two hip yaw-pitch joints are one
motor, so RHipYawPitch always equals LHipYawPitch and is never sent or commanded. The
model has both joints (tied by an equality); `MODEL_JOINT_NAMES` lists them all.
"""

JOINT_NAMES: tuple[str, ...] = (
    "HeadYaw", "HeadPitch",
    "LShoulderPitch", "LShoulderRoll", "LElbowYaw", "LElbowRoll", "LWristYaw",
    "LHipYawPitch", "LHipRoll", "LHipPitch", "LKneePitch", "LAnklePitch", "LAnkleRoll",
    "RHipRoll", "RHipPitch", "RKneePitch", "RAnklePitch", "RAnkleRoll",
    "RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll", "RWristYaw",
)

COUPLED_JOINT = "RHipYawPitch"
COUPLED_TO = "LHipYawPitch"

MODEL_JOINT_NAMES: tuple[str, ...] = JOINT_NAMES + (COUPLED_JOINT,)

N_JOINTS = len(JOINT_NAMES)

FOOT_NAMES: tuple[str, str] = ("left", "right")

# Order of the eight foot force values: left FL, FR, RL, RR, then right (as LoLA's FSR).
FSR_NAMES: tuple[str, ...] = tuple(
    f"{foot}_{corner}" for foot in FOOT_NAMES for corner in ("front_left", "front_right", "rear_left", "rear_right")
)
