"""A fuzzer for the wire: it joins a running session (the open star: no credentials
needed) and sends ``--count`` payloads to every subscriber and queryable of the session,
each one something every receiver must refuse, counting what it sent per key. Run as a
script:

    python tests/system/fuzzer.py --connect EP --session S --robots red,blue --count 10000 --out report.json

It learns the session's current tick and a real payload of each key from the traffic
itself, then mutates those: random and truncated bytes, maps that are not messages, wrong
schema versions and type tags, unknown fields, ticks at the integer limits (2^62, 2^63 - 1,
2^64 - 1, -1), from the far future (+10^6) and from the past (-50, where a past tick is
refused: sensors, commands, world state, status, plan), NaN and infinite floats, huge
arrays and payloads, other robots' names, DELETEs; keys of robots not in the episode and
keys outside the layout; sensing questions that are garbage, about ticks not held, or
asked on another robot's key. Never a plausible message: a correct receiver refuses
every one, so the counts of refusals must match what was sent.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import signal
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import msgpack
import zenoh

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from messages.keys import Keys  # noqa: E402
from messages.sensing import LineOfSightRequest, ObstacleRequest  # noqa: E402
from messages.version import SCHEMA_VERSION  # noqa: E402
from messages.world import WorldState  # noqa: E402
from world_sim.zenoh_session import load_config, open_session  # noqa: E402

CLIENT = REPO / "deploy" / "zenoh" / "local-client.json5"
BLOCK = zenoh.CongestionControl.BLOCK
QUERY_SHARE = 0.1
PAST_REFUSED = ("sensors/", "command/", "status/", "plan/")  # with the world's state and progress: where a past tick is refused


class Fuzzer:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.keys = Keys(args.session)
        self.robots = args.robots.split(",")
        self.random = random.Random(args.seed)
        self.bases: dict[str, dict] = {}  # key -> a real payload's map
        self.tick = -1
        self.lock = threading.Lock()
        self.sent: Counter[str] = Counter()  # key (after the session prefix) -> payloads put
        self.asked: Counter[str] = Counter()  # key -> questions asked
        self.errors: Counter[str] = Counter()  # key -> error replies
        self.answers: Counter[str] = Counter()  # key -> valid answers (must stay 0)

    def on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        if sample.kind != zenoh.SampleKind.PUT:
            return
        payload = sample.payload.to_bytes()
        try:
            body = msgpack.unpackb(payload, raw=False)
        except Exception:  # noqa: BLE001 - not ours to judge
            return
        if not isinstance(body, dict):
            return
        with self.lock:
            self.bases.setdefault(key, body)
            if key == self.keys.world_state():
                self.tick = max(self.tick, WorldState.decode(payload).tick)

    # --- what to send ----------------------------------------------------------------------

    def targets(self) -> list[str]:
        k = self.keys
        keys = [k.world_state(), k.world_progress(), k.world_events(), k.episode(), f"{k.prefix}/bogus/kind", f"{k.prefix}/sensors/green",
                k.command("green")]
        for robot in self.robots:
            keys += [k.sensors(robot), k.command(robot), k.status(robot), k.plan(robot), k.body(robot), k.pose(robot)]
        return keys

    def payload(self, key: str, tick: int) -> bytes | None:
        """One payload every receiver of ``key`` must refuse (None: a DELETE)."""
        r = self.random
        rest = key[len(self.keys.prefix) + 1:]
        past_refused = rest in ("world/state", "world/progress") or (rest.startswith(PAST_REFUSED)
                                                                    and not rest.endswith("/green"))
        base = self.bases.get(key)
        choices = ["bytes", "truncated", "not a map", "delete", "huge"]
        if base is not None:
            choices += ["version", "type", "unknown field", "float", "array"]
            if "tick" in base:
                choices += ["tick limit", "tick limit", "future"]
                if past_refused and tick >= 100:
                    choices.append("past")
            if "robot" in base:
                choices.append("robot")
        choice = r.choice(choices)
        if choice == "bytes":
            return bytes(r.getrandbits(8) for _ in range(r.randrange(0, 200)))
        if choice == "truncated":
            full = msgpack.packb(base if base is not None else {"schema": SCHEMA_VERSION, "type": "Status"})
            return full[: r.randrange(0, max(1, len(full) - 1))]
        if choice == "not a map":
            return msgpack.packb(r.choice([[1, 2, 3], 7, "text", None, b"\x00" * 10]))
        if choice == "delete":
            return None
        if choice == "huge":
            return bytes(300_000)
        body = dict(base)
        if choice == "version":
            body["schema"] = r.choice([SCHEMA_VERSION + 1, SCHEMA_VERSION - 1, 2**63 - 1, "1"])
        elif choice == "type":
            body["type"] = r.choice(["Bogus", "WorldState" if "WorldState" != body.get("type") else "Plan", ""])
        elif choice == "unknown field":
            body["bogus"] = 1
        elif choice == "float":
            floats = [name for name, value in body.items() if isinstance(value, float)]
            body[r.choice(floats) if floats else "time"] = r.choice([math.nan, math.inf, -math.inf])
        elif choice == "array":
            arrays = [name for name, value in body.items() if isinstance(value, bytes)]
            if arrays:
                body[r.choice(arrays)] = bytes(8 * r.choice([1, 3, 10_001]) + r.choice([0, 3]))
            else:
                body["type"] = "Bogus"
        elif choice == "tick limit":
            body["tick"] = r.choice([2**62, 2**63 - 1, 2**64 - 1, -1, -(2**63)])
        elif choice == "future":
            body["tick"] = tick + 10**6 + r.randrange(1000)
        elif choice == "past":
            body["tick"] = tick - 50 - r.randrange(50)
        elif choice == "robot":
            body["robot"] = r.choice([name for name in [*self.robots, "green"] if not key.endswith("/" + name)])
        return msgpack.packb(body, use_bin_type=True)

    def question(self, tick: int) -> tuple[str, bytes | None]:
        r = self.random
        k = self.keys
        robot = r.choice(self.robots)
        kind = r.choice(["los", "obstacle"])
        key = k.los_query(robot) if kind == "los" else k.obstacle_query(robot)
        request = LineOfSightRequest if kind == "los" else ObstacleRequest
        choice = r.choice(["bytes", "none", "future", "old", "limit", "robot", "green"])
        if choice == "bytes":
            return key, bytes(r.getrandbits(8) for _ in range(r.randrange(1, 100)))
        if choice == "none":
            return key, None
        if choice == "future":
            return key, request(robot=robot, tick=tick + 10**6).encode()
        if choice == "old" and tick > 1000:
            return key, request(robot=robot, tick=tick - 1000).encode()  # long out of the world's history
        if choice == "robot":
            other = next(name for name in self.robots if name != robot)
            return key, request(robot=other, tick=max(0, tick)).encode()
        if choice == "green":
            return f"{k.prefix}/{kind}/green", request(robot="green", tick=max(0, tick)).encode()
        return key, request(robot=robot, tick=2**63 - 1).encode()

    # --- the run -------------------------------------------------------------------------

    def on_reply(self, key: str):
        def handle(reply: zenoh.Reply) -> None:
            with self.lock:
                (self.answers if reply.ok is not None else self.errors)[key] += 1
        return handle

    def run(self, stop: threading.Event) -> None:
        args = self.args
        session = open_session(load_config(CLIENT, connect=[args.connect]), retry_s=20.0)
        try:
            session.declare_subscriber(self.keys.everything(), self.on_sample, allowed_origin=zenoh.Locality.REMOTE)
            while not stop.is_set():  # the session's first ticks, and a real payload of most keys
                with self.lock:
                    if self.tick >= args.start_tick:
                        break
                time.sleep(0.01)
            self.started_tick = self.tick
            targets = self.targets()
            period = 1.0 / args.rate
            next_at = time.monotonic()
            prefix = len(self.keys.prefix) + 1
            for _ in range(args.count):
                if stop.is_set():
                    break
                with self.lock:
                    tick = self.tick
                if self.random.random() < QUERY_SHARE:
                    key, payload = self.question(tick)
                    self.asked[key[prefix:]] += 1
                    session.get(key, self.on_reply(key[prefix:]), payload=payload, timeout=2.0)
                else:
                    key = self.random.choice(targets)
                    payload = self.payload(key, tick)
                    if payload is None:
                        session.delete(key, congestion_control=BLOCK)
                    else:
                        session.put(key, payload, congestion_control=BLOCK)
                    self.sent[key[prefix:]] += 1
                next_at += period
                pause = next_at - time.monotonic()
                if pause > 0:
                    time.sleep(pause)
            with self.lock:
                self.finished_tick = self.tick
            time.sleep(2.5)  # the last questions' answers
        finally:
            session.close()

    def report(self) -> dict:
        with self.lock:
            return {"sent": dict(self.sent), "asked": dict(self.asked), "errors": dict(self.errors),
                    "answers": dict(self.answers), "started_tick": getattr(self, "started_tick", None),
                    "finished_tick": getattr(self, "finished_tick", None), "bases": sorted(self.bases)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connect", required=True)
    parser.add_argument("--session", required=True)
    parser.add_argument("--robots", required=True)
    parser.add_argument("--count", type=int, default=10_000)
    parser.add_argument("--rate", type=float, default=1000.0, help="payloads per second")
    parser.add_argument("--start-tick", type=int, default=100, help="begin once the world is this far")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", required=True, type=Path)
    args = parser.parse_args()
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    fuzzer = Fuzzer(args)
    try:
        fuzzer.run(stop)
    finally:
        args.out.write_text(json.dumps(fuzzer.report()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
