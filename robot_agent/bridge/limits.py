"""The joints' ranges and no-load speeds the safety layer clamps targets to, read from the
robot's one model file (`messages/nao/nao_h25.xml`, generated from the published figures
in nao-facts) with the standard library, so the robot needs no MuJoCo to read it."""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from messages import nao
from messages.robot import JOINT_NAMES


@dataclass(frozen=True, eq=False)
class JointLimits:
    lower: np.ndarray  # (23,) rad, wire joint order
    upper: np.ndarray  # (23,) rad
    speed: np.ndarray  # (23,) rad/s, no load

    @classmethod
    def from_model(cls, path: str | Path = nao.MODEL_PATH) -> JointLimits:
        """Ranges from each joint's `range`, speeds from its velocity servo's `ctrlrange`
        (the model's servos are limited to the published no-load speeds)."""
        root = ElementTree.parse(Path(path)).getroot()
        ranges = {j.attrib["name"]: j.attrib["range"] for j in root.iter("joint") if "range" in j.attrib}
        speeds = {v.attrib["joint"]: v.attrib["ctrlrange"] for v in root.iter("velocity")}
        missing = [name for name in JOINT_NAMES if name not in ranges or name not in speeds]
        if missing:
            raise ValueError(f"{path}: no range or velocity servo for {missing}")
        lower, upper = np.array([[float(x) for x in ranges[name].split()] for name in JOINT_NAMES]).T
        speed = np.array([float(speeds[name].split()[1]) for name in JOINT_NAMES])
        if not (np.all(lower < upper) and np.all(speed > 0)):
            raise ValueError(f"{path}: a joint range is empty or a speed not positive")
        return cls(lower, upper, speed)
