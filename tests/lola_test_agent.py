"""A small client on the wire that plays a NAO's agent for the bridge's tests: it answers
every `Proprioception` on `sensors/<robot>` with a `JointCommand` for that tick, and
declares the agent's liveliness token once it listens (as the real agent does).

    python tests/lola_test_agent.py --connect EP --session S --robot red --mode stand

Modes (targets in the wire's joint order, stiffness 1 unless said):
- stand: the NAO's stand pose, every tick;
- abuse: the stand pose, but HeadYaw jumps between -1 and +1 rad every 25 ticks (far too
  fast), HeadPitch, LShoulderRoll and RElbowRoll beyond their ranges, and LElbowYaw at
  stiffness 0 with a target 1.5 rad from where the arm hangs.
`--answers N` stops answering after N commands but stays alive (late, then silent).
Runs until SIGTERM/SIGKILL; on SIGTERM prints how many commands it sent.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from pathlib import Path

import numpy as np
import zenoh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from messages import nao  # noqa: E402
from messages.body import JointCommand, Proprioception  # noqa: E402
from messages.inbox import Inbox  # noqa: E402
from messages.keys import Keys  # noqa: E402
from messages.robot import JOINT_NAMES, N_JOINTS  # noqa: E402

STAND = np.array([nao.STAND_POSE.get(name, 0.0) for name in JOINT_NAMES])
JUMP_EVERY = 25
OUT_OF_RANGE = {"HeadPitch": 1.0, "LShoulderRoll": -1.0, "RElbowRoll": 2.0}
LIMP_JOINT, LIMP_TARGET = "LElbowYaw", 1.5


def targets(mode: str, tick: int) -> tuple[np.ndarray, np.ndarray]:
    position, stiffness = STAND.copy(), np.ones(N_JOINTS)
    if mode == "abuse":
        position[JOINT_NAMES.index("HeadYaw")] = 1.0 if (tick // JUMP_EVERY) % 2 else -1.0
        for name, value in OUT_OF_RANGE.items():
            position[JOINT_NAMES.index(name)] = value
        position[JOINT_NAMES.index(LIMP_JOINT)] = LIMP_TARGET
        stiffness[JOINT_NAMES.index(LIMP_JOINT)] = 0.0
    return position, stiffness


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--connect", required=True)
    parser.add_argument("--session", required=True)
    parser.add_argument("--robot", required=True)
    parser.add_argument("--mode", choices=("stand", "abuse"), default="stand")
    parser.add_argument("--answers", type=int, default=None)
    args = parser.parse_args()
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    config = zenoh.Config.from_file(str(Path(__file__).resolve().parents[1] / "deploy" / "zenoh" / "local-client.json5"))
    config.insert_json5("connect/endpoints", json.dumps([args.connect]))
    session = zenoh.open(config)
    keys = Keys(args.session)
    sent = 0
    try:
        inbox = Inbox(session, keys.sensors(args.robot), keys.sensors(args.robot))
        publisher = session.declare_publisher(keys.command(args.robot), congestion_control=zenoh.CongestionControl.BLOCK,
                                              express=True)
        token = session.liveliness().declare_token(keys.liveliness("agent", args.robot))  # noqa: F841 - held
        while not stop.is_set():
            sample = inbox.take(0.1)
            if sample is None:
                continue
            sensed = Proprioception.decode(sample.payload.to_bytes())
            if args.answers is not None and sent >= args.answers:
                continue
            position, stiffness = targets(args.mode, sensed.tick)
            publisher.put(JointCommand(robot=args.robot, tick=sensed.tick, joint_position=position,
                                       joint_velocity=np.zeros(N_JOINTS), stiffness=stiffness).encode())
            sent += 1
    finally:
        session.close()
    print(json.dumps({"sent": sent}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
