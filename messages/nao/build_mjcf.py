"""Generate `nao_h25.xml`, our MJCF of one NAO H25 (v6), from the published figures.

`python -m messages.nao.build_mjcf` rewrites the XML; a test checks the committed file
equals this output, so change the tables here and regenerate, never edit the XML.

Choices the published figures do not settle:
- Each link's mass sits at its published CoM with the inertia of a solid primitive
  (box, cylinder or sphere) of roughly the link's size at that mass. Geoms carry no mass
  (`inertiafromgeom="false"`), so collision shapes can be changed without moving mass.
- Servo: `pos_<J>` (kp 150) + `vel_<J>` (kv 2.5) summed and clamped at the joint's
  published torque by `actuatorfrcrange`. kp 150 keeps this model's standing knee sag
  below 0.01 rad without saturating the ankle (kp 300 saturated it in 15 % of a walk, kp 60
  lagged 0.04 rad). The velocity servo is fed the commanded joint
  velocity: a position servo alone trails a moving target by about kv/kp, the feed-forward
  removes most of that lag. Its ctrlrange is the published no-load speed.
- Armature 0.005 kg m² is about a rotor's inertia through a ~200:1 gearbox and keeps the
  light distal links from chattering at 2 ms; damping 0.1 N m s/rad stands for gearbox and
  back-EMF losses so a limp joint does not swing freely, small against kv.
- Torques for head and arms are not in our facts sheet; we use NAO's published effort
  limits for those joints (HeadYaw 1.547, HeadPitch 1.532, ShoulderPitch 1.329,
  ShoulderRoll 1.7835, ElbowYaw 1.547, ElbowRoll 1.532, WristYaw 0.4075 N m).
- RHipYawPitch has no actuator: an equality makes it follow LHipYawPitch, as the one
  motor does on the robot. The equality force is not torque-limited (the real motor's
  single limit is shared by both joints).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

from messages import nao
from messages.robot import COUPLED_JOINT, COUPLED_TO, FOOT_NAMES, FSR_NAMES, JOINT_NAMES

NECK_OFFSET_Z = 0.1265
SHOULDER_OFFSET_Y = 0.098
SHOULDER_OFFSET_Z = 0.100
UPPER_ARM_LENGTH = 0.105
ELBOW_OFFSET_Y = 0.015
LOWER_ARM_LENGTH = 0.05595
HAND_OFFSET_X = 0.05775
HAND_OFFSET_Z = 0.01231

KP = 150.0
KV = 2.5
ARMATURE = 0.005
DAMPING = 0.1

X, Y, Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
HALF = math.sqrt(0.5)

WHITE = (0.92, 0.92, 0.9, 1.0)
GREY = (0.45, 0.47, 0.5, 1.0)
SOLE = (0.2, 0.2, 0.22, 1.0)


@dataclass(frozen=True)
class JointSpec:
    name: str
    axis: tuple[float, float, float]
    lower: float
    upper: float
    torque: float  # N m
    speed: float  # rad/s, no load


def _joint_table() -> dict[str, JointSpec]:
    leg_strong, leg_pitch = 3.35, 3.02
    rows = [
        JointSpec("HeadYaw", Z, -2.0857, 2.0857, 1.547, 8.27),
        JointSpec("HeadPitch", Y, -0.6720, 0.5149, 1.532, 7.19),
        JointSpec("LShoulderPitch", Y, -2.0857, 2.0857, 1.329, 8.27),
        JointSpec("LShoulderRoll", Z, -0.3142, 1.3265, 1.7835, 7.19),
        JointSpec("LElbowYaw", X, -2.0857, 2.0857, 1.547, 8.27),
        JointSpec("LElbowRoll", Z, -1.5446, -0.0349, 1.532, 7.19),
        JointSpec("LWristYaw", X, -1.8238, 1.8238, 0.4075, 24.6),
        JointSpec("LHipYawPitch", (0.0, HALF, -HALF), -1.145303, 0.740810, leg_strong, 4.16),
        JointSpec("LHipRoll", X, -0.379472, 0.790477, leg_strong, 4.16),
        JointSpec("LHipPitch", Y, -1.535889, 0.484090, leg_pitch, 6.40),
        JointSpec("LKneePitch", Y, -0.092346, 2.112528, leg_pitch, 6.40),
        JointSpec("LAnklePitch", Y, -1.189516, 0.922747, leg_pitch, 6.40),
        JointSpec("LAnkleRoll", X, -0.397880, 0.769001, leg_strong, 4.16),
        JointSpec("RHipYawPitch", (0.0, HALF, HALF), -1.145303, 0.740810, leg_strong, 4.16),
        JointSpec("RHipRoll", X, -0.790477, 0.379472, leg_strong, 4.16),
        JointSpec("RHipPitch", Y, -1.535889, 0.484090, leg_pitch, 6.40),
        JointSpec("RKneePitch", Y, -0.103083, 2.120198, leg_pitch, 6.40),
        JointSpec("RAnklePitch", Y, -1.186448, 0.932056, leg_pitch, 6.40),
        JointSpec("RAnkleRoll", X, -0.768992, 0.397935, leg_strong, 4.16),
        JointSpec("RShoulderPitch", Y, -2.0857, 2.0857, 1.329, 8.27),
        JointSpec("RShoulderRoll", Z, -1.3265, 0.3142, 1.7835, 7.19),
        JointSpec("RElbowYaw", X, -2.0857, 2.0857, 1.547, 8.27),
        JointSpec("RElbowRoll", Z, 0.0349, 1.5446, 1.532, 7.19),
        JointSpec("RWristYaw", X, -1.8238, 1.8238, 0.4075, 24.6),
    ]
    return {row.name: row for row in rows}


JOINTS = _joint_table()


@dataclass(frozen=True)
class Shape:
    """The solid primitive whose inertia a link gets, centred at its CoM, axis-aligned.

    box: dims = full sizes (x, y, z); cylinder: (radius, length, axis index); sphere: (radius,).
    """

    kind: str
    dims: tuple[float, ...]

    def diag_inertia(self, mass: float) -> tuple[float, float, float]:
        if self.kind == "box":
            x, y, z = self.dims
            return (mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12)
        if self.kind == "cylinder":
            radius, length, axis = self.dims
            along = mass * radius * radius / 2
            across = mass * (3 * radius * radius + length * length) / 12
            return tuple(along if i == axis else across for i in range(3))
        if self.kind == "sphere":
            (radius,) = self.dims
            moment = 2 * mass * radius * radius / 5
            return (moment, moment, moment)
        raise ValueError(f"unknown shape kind {self.kind!r}")


def box(x: float, y: float, z: float) -> Shape:
    return Shape("box", (x, y, z))


def cylinder(radius: float, length: float, axis: int) -> Shape:
    return Shape("cylinder", (radius, length, axis))


def sphere(radius: float) -> Shape:
    return Shape("sphere", (radius,))


@dataclass(frozen=True)
class Geom:
    """A massless shape. collides: "body" (with the environment), "foot" (environment and
    soles) or None (visual only)."""

    kind: str
    size: tuple[float, ...]
    pos: tuple[float, float, float] | None = None
    fromto: tuple[float, ...] | None = None
    collides: str | None = None
    rgba: tuple[float, ...] = WHITE
    name: str | None = None


@dataclass(frozen=True)
class Site:
    name: str
    pos: tuple[float, float, float]
    size: float = 0.004


@dataclass(frozen=True)
class Link:
    """A body, its joint to the parent (None: the free-floating root) and its mass."""

    body: str
    pos: tuple[float, float, float]
    joint: str | None
    mass: float
    com: tuple[float, float, float]
    shape: Shape
    geoms: tuple[Geom, ...] = ()
    sites: tuple[Site, ...] = ()
    children: tuple["Link", ...] = ()


def _capsule(a, b, radius, collides="body", rgba=WHITE) -> Geom:
    return Geom("capsule", (radius,), fromto=(*a, *b), collides=collides, rgba=rgba)


def _box(pos, half, collides=None, rgba=GREY, name=None) -> Geom:
    return Geom("box", half, pos=pos, collides=collides, rgba=rgba, name=name)


def _head() -> Link:
    head = Link(
        "Head", (0.0, 0.0, 0.0), "HeadPitch", 0.65973, (0.00109, 0.00146, 0.05719), sphere(0.065),
        geoms=(Geom("sphere", (0.065,), pos=(0.0, 0.0, 0.058), collides="body"),),
    )
    return Link(
        "Neck", (0.0, 0.0, NECK_OFFSET_Z), "HeadYaw", 0.07842, (-1e-5, 0.0, -0.02742),
        cylinder(0.015, 0.05, 2),
        geoms=(Geom("cylinder", (0.015,), fromto=(0, 0, -0.045, 0, 0, 0), rgba=GREY),),
        children=(head,),
    )


def _arm(side: str) -> Link:
    """side "L" or "R"; the figures written here are the left side's, the right mirrors y."""
    s = 1.0 if side == "L" else -1.0
    hand = Link(
        f"{side}Hand", (LOWER_ARM_LENGTH, 0.0, 0.0), f"{side}WristYaw",
        0.18533, (0.03434, -s * 0.00088, 0.00308), box(0.08, 0.04, 0.045),
        geoms=(_capsule((0.012, 0.0, -0.004), (HAND_OFFSET_X, 0.0, -HAND_OFFSET_Z), 0.02),),
    )
    forearm = Link(
        f"{side}ForeArm", (0.0, 0.0, 0.0), f"{side}ElbowRoll",
        0.07761, (0.02556, s * 0.00281, 0.00076), cylinder(0.022, 0.05, 0),
        geoms=(_capsule((0.0, 0.0, 0.0), (LOWER_ARM_LENGTH - 0.01, 0.0, 0.0), 0.022),),
        children=(hand,),
    )
    elbow = Link(
        f"{side}Elbow", (UPPER_ARM_LENGTH, s * ELBOW_OFFSET_Y, 0.0), f"{side}ElbowYaw",
        0.06483, (-0.02744, 0.0, -0.00014), cylinder(0.02, 0.05, 0),
        geoms=(Geom("cylinder", (0.02,), fromto=(-0.045, 0, 0, 0, 0, 0), rgba=GREY),),
        children=(forearm,),
    )
    biceps = Link(
        f"{side}Biceps", (0.0, 0.0, 0.0), f"{side}ShoulderRoll",
        0.15777, (0.02455, s * 0.00563, 0.0033), cylinder(0.025, 0.09, 0),
        geoms=(_capsule((0.0, s * 0.005, 0.0), (UPPER_ARM_LENGTH - 0.045, s * ELBOW_OFFSET_Y, 0.0), 0.025),),
        children=(elbow,),
    )
    return Link(
        f"{side}Shoulder", (0.0, s * SHOULDER_OFFSET_Y, SHOULDER_OFFSET_Z), f"{side}ShoulderPitch",
        0.09304, (-0.00165, -s * 0.02663, 0.00014), box(0.04, 0.05, 0.04),
        geoms=(_box((0.0, -s * 0.015, 0.0), (0.02, 0.025, 0.02)),),
        children=(biceps,),
    )


def _foot_sites(foot: str) -> tuple[Site, ...]:
    sole_z = -nao.FOOT_HEIGHT
    sites = [Site(nao.sole_site_name(foot), (0.0, 0.0, sole_z), 0.006)]
    corners = [name for name in FSR_NAMES if name.startswith(foot + "_")]
    for name, (x, y) in zip(corners, nao.FSR_POSITIONS[foot], strict=True):
        sites.append(Site(nao.fsr_site_name(name), (x, y, sole_z)))
    return tuple(sites)


def _leg(side: str) -> Link:
    s = 1.0 if side == "L" else -1.0
    foot = "left" if side == "L" else "right"
    x_min, x_max, y_min, y_max = nao.sole_rectangle(foot)
    sole_half_z = 0.01
    sole = _box(
        ((x_min + x_max) / 2, (y_min + y_max) / 2, -nao.FOOT_HEIGHT + sole_half_z),
        ((x_max - x_min) / 2, (y_max - y_min) / 2, sole_half_z),
        collides="foot", rgba=SOLE, name=nao.sole_geom_name(foot),
    )
    foot_link = Link(
        f"{side}Foot", (0.0, 0.0, 0.0), f"{side}AnkleRoll",
        0.17184, (0.02542, s * 0.0033, -0.03239), box(0.15, 0.089, 0.025),
        geoms=(sole, _box((0.015, 0.0, -0.022), (0.04, 0.03, 0.014), rgba=WHITE)),
        sites=_foot_sites(foot),
    )
    ankle = Link(
        f"{side}Ankle", (0.0, 0.0, -nao.TIBIA_LENGTH), f"{side}AnklePitch",
        0.13416, (0.00045, s * 0.00029, 0.00685), box(0.04, 0.04, 0.04),
        geoms=(_box((0.0, 0.0, 0.0), (0.02, 0.02, 0.02)),),
        children=(foot_link,),
    )
    tibia = Link(
        f"{side}Tibia", (0.0, 0.0, -nao.THIGH_LENGTH), f"{side}KneePitch",
        0.30142, (0.00453, s * 0.00225, -0.04936), cylinder(0.025, 0.1, 2),
        geoms=(_capsule((0.005, 0.0, -0.01), (0.005, 0.0, -0.075), 0.025),),
        children=(ankle,),
    )
    thigh = Link(
        f"{side}Thigh", (0.0, 0.0, 0.0), f"{side}HipPitch",
        0.38968, (0.00138, s * 0.00221, -0.05373), cylinder(0.03, 0.1, 2),
        geoms=(_capsule((0.0, 0.0, -0.02), (0.0, 0.0, -0.09), 0.03),),
        children=(tibia,),
    )
    hip = Link(
        f"{side}Hip", (0.0, 0.0, 0.0), f"{side}HipRoll",
        0.14053, (-0.01549, s * 0.00029, -0.00515), box(0.06, 0.04, 0.04),
        geoms=(_box((-0.01, 0.0, 0.0), (0.03, 0.02, 0.02)),),
        children=(thigh,),
    )
    return Link(
        f"{side}Pelvis", (0.0, s * nao.HIP_OFFSET_Y, -nao.HIP_OFFSET_Z), f"{side}HipYawPitch",
        0.06981, (-0.00781, -s * 0.01114, 0.02661), box(0.03, 0.03, 0.03),
        geoms=(_box((-0.005, -s * 0.01, 0.02), (0.015, 0.015, 0.015)),),
        children=(hip,),
    )


def robot_tree() -> Link:
    # Children order sets MuJoCo's qpos order: head, left arm, left leg, right leg, right
    # arm, i.e. the wire order with RHipYawPitch at the start of the right leg.
    return Link(
        nao.TORSO_BODY, (0.0, 0.0, 0.0), None, 1.04956, (-0.00413, 0.0, 0.04342), box(0.09, 0.12, 0.16),
        geoms=(_box((-0.008, 0.0, 0.03), (0.045, 0.06, 0.09), collides="body", rgba=WHITE),),
        sites=(Site(nao.IMU_SITE, nao.IMU_POSITION, 0.005),),
        children=(_head(), _arm("L"), _leg("L"), _leg("R"), _arm("R")),
    )


def walk(link: Link):
    yield link
    for child in link.children:
        yield from walk(child)


def stand_root_height() -> float:
    """Torso height that puts both soles on z = 0 in the stand pose (legs in the
    sagittal plane, sole parallel to the torso)."""
    pose = nao.STAND_POSE
    for side in "LR":
        assert pose.get(f"{side}HipRoll", 0.0) == 0.0 and pose.get(f"{side}AnkleRoll", 0.0) == 0.0
        assert pose.get(f"{side}HipYawPitch", 0.0) == 0.0
        hip, knee, ankle = (pose.get(f"{side}{j}", 0.0) for j in ("HipPitch", "KneePitch", "AnklePitch"))
        assert abs(hip + knee + ankle) < 1e-12, "stand pose must keep the sole flat"
    hip, knee = pose["LHipPitch"], pose["LKneePitch"]
    assert (hip, knee) == (pose["RHipPitch"], pose["RKneePitch"])
    return nao.HIP_OFFSET_Z + nao.THIGH_LENGTH * math.cos(hip) + nao.TIBIA_LENGTH * math.cos(hip + knee) + nao.FOOT_HEIGHT


def fmt(*values: float) -> str:
    # 10 significant digits survive last-bit libm differences, so the file is the same everywhere.
    out = []
    for v in values:
        text = f"{v:.10g}"
        out.append("0" if text == "-0" else text)
    return " ".join(out)


def fmt_exact(*values: float) -> str:
    # For unit axes: sqrt is correctly rounded everywhere, and MuJoCo normalises an axis
    # while pinocchio may not, so keep every digit.
    return " ".join("0" if f"{v:.17g}" == "-0" else f"{v:.17g}" for v in values)


def _collision_attrs(collides: str | None) -> dict[str, str]:
    if collides == "body":
        return {"contype": str(nao.COLLIDE_BODY), "conaffinity": str(nao.COLLIDE_ENVIRONMENT)}
    if collides == "foot":
        return {"contype": str(nao.COLLIDE_FOOT), "conaffinity": str(nao.COLLIDE_ENVIRONMENT | nao.COLLIDE_FOOT)}
    return {"contype": "0", "conaffinity": "0", "group": "1"}


def _geom_element(parent: ET.Element, geom: Geom) -> None:
    attrs = {"name": geom.name} if geom.name else {}
    attrs["type"] = geom.kind
    attrs["size"] = fmt(*geom.size)
    if geom.fromto is not None:
        attrs["fromto"] = fmt(*geom.fromto)
    if geom.pos is not None:
        attrs["pos"] = fmt(*geom.pos)
    attrs.update(_collision_attrs(geom.collides))
    attrs["rgba"] = fmt(*geom.rgba)
    ET.SubElement(parent, "geom", attrs)


def _body_element(parent: ET.Element, link: Link) -> None:
    body = ET.SubElement(parent, "body", {"name": link.body, "pos": fmt(*link.pos)})
    ET.SubElement(body, "inertial", {
        "pos": fmt(*link.com), "mass": fmt(link.mass), "diaginertia": fmt(*link.shape.diag_inertia(link.mass)),
    })
    if link.joint is None:
        ET.SubElement(body, "freejoint", {"name": "root"})
    else:
        spec = JOINTS[link.joint]
        ET.SubElement(body, "joint", {
            "name": spec.name, "type": "hinge", "axis": fmt_exact(*spec.axis),
            "range": fmt(spec.lower, spec.upper), "limited": "true",
            "actuatorfrcrange": fmt(-spec.torque, spec.torque), "actuatorfrclimited": "true",
            "armature": fmt(ARMATURE), "damping": fmt(DAMPING),
        })
    for geom in link.geoms:
        _geom_element(body, geom)
    for site in link.sites:
        ET.SubElement(body, "site", {"name": site.name, "pos": fmt(*site.pos), "size": fmt(site.size), "group": "3"})
    for child in link.children:
        _body_element(body, child)


def build_xml() -> str:
    tree = robot_tree()
    root = ET.Element("mujoco", {"model": "nao_h25"})
    root.append(ET.Comment(" Generated by `python -m messages.nao.build_mjcf`; do not edit. "))
    ET.SubElement(root, "compiler", {"angle": "radian", "autolimits": "true", "inertiafromgeom": "false"})
    # Elliptic cones with impratio 10 keep the soles from creeping under tangential load.
    ET.SubElement(root, "option", {
        "timestep": "0.002", "integrator": "implicitfast", "cone": "elliptic", "impratio": "10",
    })
    _body_element(ET.SubElement(root, "worldbody"), tree)

    equality = ET.SubElement(root, "equality")
    # solref at its floor (2 timesteps): the default 0.02 s let the two joints part by
    # 0.012 rad under a standing hip yaw swing, 0.004 s keeps them within 0.001 rad.
    ET.SubElement(equality, "joint", {
        "name": "hip_yaw_pitch_coupling", "joint1": COUPLED_JOINT, "joint2": COUPLED_TO, "polycoef": "0 1 0 0 0",
        "solref": "0.004 1",
    })

    actuator = ET.SubElement(root, "actuator")
    for name in JOINT_NAMES:
        spec = JOINTS[name]
        ET.SubElement(actuator, "position", {
            "name": nao.position_actuator_name(name), "joint": name, "kp": fmt(KP),
            "ctrlrange": fmt(spec.lower, spec.upper), "ctrllimited": "true",
        })
    for name in JOINT_NAMES:
        spec = JOINTS[name]
        ET.SubElement(actuator, "velocity", {
            "name": nao.velocity_actuator_name(name), "joint": name, "kv": fmt(KV),
            "ctrlrange": fmt(-spec.speed, spec.speed), "ctrllimited": "true",
        })

    sensor = ET.SubElement(root, "sensor")
    ET.SubElement(sensor, "accelerometer", {"name": nao.IMU_ACCELEROMETER, "site": nao.IMU_SITE})
    ET.SubElement(sensor, "gyro", {"name": nao.IMU_GYRO, "site": nao.IMU_SITE})
    ET.SubElement(sensor, "framequat", {"name": nao.IMU_ORIENTATION, "objtype": "site", "objname": nao.IMU_SITE})
    for foot in FOOT_NAMES:
        # Everything touching the sole box counts, as it would press on real FSRs.
        ET.SubElement(sensor, "contact", {
            "name": nao.foot_contact_sensor_name(foot), "geom2": nao.sole_geom_name(foot),
            "data": "found force torque pos", "reduce": "netforce",
        })

    qpos = [0.0, 0.0, stand_root_height(), 1.0, 0.0, 0.0, 0.0]
    qpos += [nao.STAND_POSE.get(link.joint, 0.0) for link in walk(tree) if link.joint is not None]
    ctrl = list(nao.stand_pose()) + [0.0] * len(JOINT_NAMES)
    keyframe = ET.SubElement(root, "keyframe")
    ET.SubElement(keyframe, "key", {"name": nao.STAND_KEYFRAME, "qpos": fmt(*qpos), "ctrl": fmt(*ctrl)})

    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def main() -> None:
    nao.MODEL_PATH.write_text(build_xml(), encoding="utf-8")
    print(f"wrote {nao.MODEL_PATH}")


if __name__ == "__main__":
    main()
