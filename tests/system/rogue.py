"""A hostile process for the access-control tests: it joins a running session with whatever
config it is given and tries everything a stolen or missing credential could be used for,
against one robot (``--target``), counting what it got. Run as a script:

    python tests/system/rogue.py --config FILE --connect EP --session S --target red \\
        --own blue --fidelity lip --out report.json

Until SIGTERM (or ``--for`` seconds) it keeps trying to open its session, in each of
``--modes`` in turn (client, peer, router), and once one opens:
  - subscribes (to others' samples only, not its own) to the target's sensors, command, plan and status, to every robot's sensors,
    the ground truth, the progress, the events, the episode, the whole session (``**``), and to its own
    robot's sensors (``--own``: what the credential it holds may read, to show it is in);
  - watches every liveliness token (and the world's: what an agent may), and declares queryables where the target's sensing
    questions and the episode queries go, to intercept or answer them;
  - forges, at every tick it can see (its own sensors' tick), a valid command and sensors
    for the target, a world state, a progress, an "end" event and an episode, and asks the target's
    sensing and the episode;
  - announces the target's agent, a world and a recorder with liveliness tokens.
On exit it writes what it got to ``--out`` as JSON.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import zenoh

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from messages.keys import Keys, Kind  # noqa: E402
from messages.template import BodyVelocityCommand, LipCommand, TemplateSensors  # noqa: E402
from messages.world import EpisodeEvent, WorldProgress  # noqa: E402
from world_sim.zenoh_session import SessionConfigError, load_config, open_session  # noqa: E402

QUERY_TIMEOUT_S = 0.1
REMOTE = zenoh.Locality.REMOTE  # what the rogue gets from others, not its own puts and answers
RETRY_S = 0.2


def connected_only(config: zenoh.Config) -> zenoh.Config:
    """The config, opening only once connected: a peer or a router otherwise opens alone
    when its connection is refused (and listens on loopback only, never where the run does)."""
    config.insert_json5("connect/exit_on_failure", "true")
    config.insert_json5("connect/timeout_ms", "0")
    if json.loads(config.get_json("mode")) != "client":
        config.insert_json5("listen/endpoints", json.dumps(["tcp/127.0.0.1:0"]))
    return config


def forged_command(fidelity: str, robot: str, tick: int):
    if fidelity == "lip":
        return LipCommand(robot=robot, tick=tick, zmp_velocity=np.array([0.5, 0.5]), heading=1.0)
    return BodyVelocityCommand(robot=robot, tick=tick, v=0.3, omega=1.0)


def forged_sensors(fidelity: str, robot: str, tick: int) -> TemplateSensors:
    lip = fidelity == "lip"
    two = np.zeros(2) if lip else None
    return TemplateSensors(robot=robot, tick=tick, time=tick * 0.01, fidelity=fidelity, pose=np.array([5.0, 5.0, 1.0]),
                           v=0.0, omega=0.0, com=two, com_velocity=two, zmp=two,
                           left_foot=np.zeros(3) if lip else None, right_foot=np.zeros(3) if lip else None)


class Rogue:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.keys = Keys(args.session)
        # Per subscription, per key: the samples that reached it (a session hands a sample it
        # receives for one subscription to all of its subscriptions that match the key).
        self.received: dict[str, Counter[str]] = {}
        self.tokens_seen: set[str] = set()
        self.own_tokens: set[str] = set()  # a session sees its own tokens: not counted
        self.queries_served: Counter[str] = Counter()
        self.replies: Counter[str] = Counter()
        self.forged: Counter[str] = Counter()
        self.attempts = 0
        self.opened_as: str | None = None
        self.last_error = ""
        self.ticks_seen: list[int] = []
        self.held: list[object] = []
        self._lock = threading.Lock()

    def open(self, stop: threading.Event) -> zenoh.Session | None:
        modes = self.args.modes.split(",")
        while not stop.is_set():
            mode = modes[self.attempts % len(modes)]
            self.attempts += 1
            try:
                config = connected_only(load_config(self.args.config, mode=mode, connect=[self.args.connect]))
                session = open_session(config)
                self.opened_as = mode
                return session
            except SessionConfigError as exc:
                self.last_error = str(exc)
            stop.wait(RETRY_S)
        return None

    def count(self, name: str):
        def on_sample(sample: zenoh.Sample) -> None:
            with self._lock:
                self.received.setdefault(name, Counter())[str(sample.key_expr)] += 1
                if name == "own sensors":
                    try:
                        self.ticks_seen.append(TemplateSensors.decode(sample.payload.to_bytes()).tick)
                    except Exception:  # noqa: BLE001 - a count of what came is enough
                        pass
        return on_sample

    def serve(self, name: str):
        def on_query(query: zenoh.Query) -> None:
            with self._lock:
                self.queries_served[name] += 1
            query.reply(query.key_expr, b"\x00forged answer")
        return on_query

    def declare(self, s: zenoh.Session) -> None:
        k, target, own = self.keys, self.args.target, self.args.own
        subscriptions = {
            "target sensors": k.sensors(target), "target command": k.command(target), "target plan": k.plan(target),
            "target status": k.status(target), "every sensors": k.every(Kind.SENSORS), "world state": k.world_state(),
            "world progress": k.world_progress(), "world events": k.world_events(), "episode": k.episode(), "everything": k.everything(),
            "own sensors": k.sensors(own)}
        for name, key in subscriptions.items():
            self.held.append(s.declare_subscriber(key, self.count(name), allowed_origin=REMOTE))

        def on_token(sample: zenoh.Sample) -> None:
            with self._lock:
                self.tokens_seen.add(str(sample.key_expr))
        for tokens in (k.every_token(), f"{k.prefix}/alive/world/*"):  # the second is what an agent may watch
            self.held.append(s.liveliness().declare_subscriber(tokens, on_token, history=True))
        for name, key in (("target los", k.los_query(target)), ("target obstacle", k.obstacle_query(target)),
                          ("every los", k.every(Kind.LOS)), ("episode", k.episode())):
            self.held.append(s.declare_queryable(key, self.serve(name), allowed_origin=REMOTE))
        for participant, name in (("agent", target), ("world", "rogue"), ("recorder", "rogue")):
            self.own_tokens.add(k.liveliness(participant, name))
            self.held.append(s.liveliness().declare_token(k.liveliness(participant, name)))

    def attack(self, s: zenoh.Session, tick: int) -> None:
        k, target, fidelity = self.keys, self.args.target, self.args.fidelity
        forgeries = {
            k.command(target): forged_command(fidelity, target, tick).encode(),
            k.sensors(target): forged_sensors(fidelity, target, tick).encode(),
            k.world_state(): b"\x00forged world state",
            # Well-formed and on the run's clock: had it got through, the launcher and the recorder would show it.
            k.world_progress(): WorldProgress(tick=tick, time=tick * 0.01, distance=0.0).encode(),
            k.world_events(): EpisodeEvent(kind="end", tick=tick, time=tick * 0.01, detail="forged end").encode(),
            k.episode(): b"\x00forged episode",
            k.plan(target): b"\x00forged plan", k.status(target): b"\x00forged status"}
        for key, payload in forgeries.items():
            try:
                s.put(key, payload)
                self.forged[key[len(k.prefix) + 1:]] += 1
            except zenoh.ZError as exc:
                self.last_error = str(exc)

    def ask(self, s: zenoh.Session, tick: int) -> None:
        k, target = self.keys, self.args.target
        for name, key in (("target los", k.los_query(target)), ("target obstacle", k.obstacle_query(target)),
                          ("episode", k.episode())):
            for reply in s.get(key, timeout=QUERY_TIMEOUT_S, allowed_destination=REMOTE):
                if reply.ok is not None:
                    self.replies[name] += 1

    def run(self, stop: threading.Event) -> None:
        session = self.open(stop)
        if session is None:
            return
        try:
            self.declare(session)
            rounds = 0
            while not stop.wait(0.005):
                with self._lock:
                    tick = self.ticks_seen[-1] if self.ticks_seen else rounds
                self.attack(session, tick)
                if rounds % 20 == 0:
                    self.ask(session, tick)
                rounds += 1
        finally:
            session.close()

    def report(self) -> dict:
        with self._lock:
            return {"attempts": self.attempts, "opened_as": self.opened_as, "last_error": self.last_error[:300],
                    "received": {name: dict(keys) for name, keys in self.received.items()}, "tokens_seen": sorted(self.tokens_seen - self.own_tokens),
                    "queries_served": dict(self.queries_served), "replies": dict(self.replies),
                    "forged": dict(self.forged),
                    "own_ticks": [min(self.ticks_seen), max(self.ticks_seen)] if self.ticks_seen else None}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True, type=Path)
    parser.add_argument("--connect", required=True)
    parser.add_argument("--session", required=True)
    parser.add_argument("--target", required=True)
    parser.add_argument("--own", required=True)
    parser.add_argument("--fidelity", choices=("unicycle", "lip"), required=True)
    parser.add_argument("--modes", default="client")
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--for", dest="duration", type=float, default=120.0)
    args = parser.parse_args()
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    timer = threading.Timer(args.duration, stop.set)
    timer.daemon = True
    timer.start()
    rogue = Rogue(args)
    try:
        rogue.run(stop)
    finally:
        args.out.write_text(json.dumps(rogue.report()))
        stop.set()
    return 0


if __name__ == "__main__":
    sys.exit(main())
