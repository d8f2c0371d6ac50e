"""A forger for the clock tests: a process holding a run's real credentials (the world's,
and the target robot's agent's) that sends well-formed messages with ticks off the clock.
Run as a script:

    python tests/system/forger.py --world-config W --agent-config A --connect EP \\
        --session S --target red --fidelity lip --out report.json

With the world's credentials it reads the target's commands (the world does), which tell
it the current tick k. At the first one it sends, once each, the single messages that
are most dangerous: sensors at tick 2^62, a command at tick 2^63 - 1, an "end" event at tick
2^40. Then at every `--every`-th command it forges a command for tick k (which the agent
has answered already), one for tick k + 500 (not published yet), and sensors for tick
k - 50 and k + 10^6. Until SIGTERM; on exit it writes the counts of what it sent to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from collections import Counter
from pathlib import Path

import zenoh

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from messages.keys import Keys  # noqa: E402
from messages.template import BodyVelocityCommand, LipCommand  # noqa: E402
from messages.world import EpisodeEvent  # noqa: E402
from rogue import forged_command, forged_sensors  # noqa: E402
from world_sim.zenoh_session import load_config, open_session  # noqa: E402

COMMAND_TYPES = {"lip": LipCommand, "unicycle": BodyVelocityCommand}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name in ("--world-config", "--agent-config", "--connect", "--session", "--target", "--out"):
        parser.add_argument(name, required=True)
    parser.add_argument("--fidelity", choices=tuple(COMMAND_TYPES), required=True)
    parser.add_argument("--every", type=int, default=5)
    args = parser.parse_args()
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    keys, target, fidelity = Keys(args.session), args.target, args.fidelity
    sent: Counter[str] = Counter()
    seen = {"tick": -1, "commands": 0}
    own: set[int] = set()  # the ticks of its own forged commands, which its world session sees too
    lock = threading.Condition()
    world = open_session(load_config(Path(args.world_config), connect=[args.connect]), retry_s=20.0)
    agent = open_session(load_config(Path(args.agent_config), connect=[args.connect]), retry_s=20.0)

    def on_command(sample: zenoh.Sample) -> None:
        try:
            tick = COMMAND_TYPES[fidelity].decode(sample.payload.to_bytes()).tick
        except Exception:  # noqa: BLE001 - our own forgeries, which we never see, or junk
            return
        with lock:
            if tick > seen["tick"] and tick not in own:
                seen["tick"] = tick
                seen["commands"] += 1
                lock.notify()

    subscriber = world.declare_subscriber(keys.command(target), on_command, allowed_origin=zenoh.Locality.REMOTE)
    sensors, commands, events = keys.sensors(target), keys.command(target), keys.world_events()

    def put(session: zenoh.Session, key: str, what: str, payload: bytes, command_tick: int | None = None) -> None:
        if command_tick is not None:
            with lock:
                own.add(command_tick)
        session.put(key, payload)
        sent[what] += 1

    try:
        done = 0
        while not stop.is_set():
            with lock:
                lock.wait_for(lambda: seen["commands"] > done or stop.is_set(), timeout=0.1)
                tick, count = seen["tick"], seen["commands"]
            if count == done:
                continue
            if done == 0:
                put(world, sensors, "sensors 2^62", forged_sensors(fidelity, target, 2**62).encode())
                put(agent, commands, "command 2^63-1", forged_command(fidelity, target, 2**63 - 1).encode(), 2**63 - 1)
                put(world, events, "event 2^40", EpisodeEvent(kind="end", tick=2**40, time=2**40 * 0.01,
                                                              detail="forged end").encode())
            elif count // args.every > done // args.every:
                put(agent, commands, "command answered", forged_command(fidelity, target, tick).encode())
                put(agent, commands, "command early", forged_command(fidelity, target, tick + 500).encode(), tick + 500)
                put(world, sensors, "sensors past", forged_sensors(fidelity, target, max(0, tick - 50)).encode())
                put(world, sensors, "sensors future", forged_sensors(fidelity, target, tick + 10**6).encode())
            done = count
    finally:
        subscriber.undeclare()
        world.close()
        agent.close()
        Path(args.out).write_text(json.dumps({"sent": dict(sent), "last_tick": seen["tick"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
