"""`pursuit bench bridge`: the NAO bridge's cycle at LoLA's real-time pace.

A router, `pursuit lola-sim` (real time: a packet every 12 ms) and `pursuit nao-bridge` run as
processes; this process plays an agent that answers every Proprioception at once with the
stand pose (the agent's own cost is not the bridge's). Measured by the bridge itself: per
cycle, packet in (the sensor packet's bytes read) to packet out (the actuator packet
written), and its CPU time (every thread of the process, Zenoh's included) per cycle.

The robot's Atom E3845 is about three times slower per core than this machine: the JSON
also gives the budget that leaves (12 ms / 3) against the measured p99, as an estimate."""

from __future__ import annotations

import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np
import zenoh

from deploy.launcher import free_port
from messages import nao
from messages.body import JointCommand, Proprioception
from messages.inbox import Inbox
from messages.keys import Keys
from messages.lola import CYCLE_S
from messages.robot import JOINT_NAMES, N_JOINTS
from world_sim.zenoh_session import load_config, open_session

REPO = Path(__file__).resolve().parents[1]
CLIENT_CONFIG = REPO / "deploy" / "zenoh" / "local-client.json5"
ATOM_SLOWDOWN = 3.0  # the robot's CPU per core against this machine's, as estimated
SESSION = "bench-bridge"


def start_job(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "deploy.cli", *args], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def stop_jobs(processes: list[subprocess.Popen]) -> None:
    """End the jobs still running (SIGTERM to each one's process group, SIGKILL after 10 s)."""
    for process in processes:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGTERM)
            try:
                process.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.communicate()


def start_lola_body(session: str, socket_path: str, endpoint: str, cycles: int) -> list[subprocess.Popen]:
    """Robot red's body as the real robot's path has it: lola-sim serving ``socket_path`` in
    real time for ``cycles`` LoLA cycles (it ends when its client leaves), and nao-bridge
    on that socket; [lola-sim, bridge]."""
    sim = start_job("lola-sim", "--robot", "red", "--session", session, "--socket", socket_path, "--connect",
                    endpoint, "--duration", f"{cycles * CYCLE_S:.3f}", "--exit-when-client-leaves")
    bridge = start_job("nao-bridge", "--robot", "red", "--session", session, "--socket", socket_path,
                       "--connect", endpoint, "--connect-timeout", "30")
    return [sim, bridge]


def finish_lola_body(body: list[subprocess.Popen], cycles: int) -> tuple[dict, dict]:
    """The bridge's and lola-sim's summaries once lola-sim's time is up (the bridge ends
    when its socket closes); RuntimeError with their logs if either gave none."""
    sim, bridge = body
    out, err = bridge.communicate(timeout=cycles * CYCLE_S * 3 + 120)
    sim_out, sim_err = sim.communicate(timeout=60)
    try:
        return json.loads(out.strip().splitlines()[-1]), json.loads(sim_out.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError):
        raise RuntimeError(f"the bridge or lola-sim gave no summary:\n{err[-2000:]}\n{sim_err[-2000:]}") from None


def _answer(session: zenoh.Session, robot: str, stop: threading.Event, answered: list[int]) -> None:
    """An agent that answers each measurement at once with the stand pose."""
    keys = Keys(SESSION)
    inbox = Inbox(session, keys.sensors(robot), keys.sensors(robot))
    publisher = session.declare_publisher(keys.command(robot), express=True)
    token = session.liveliness().declare_token(keys.liveliness("agent", robot))
    stand = np.array(nao.stand_pose())
    zeros, ones = np.zeros(N_JOINTS), np.ones(N_JOINTS)
    while not stop.is_set():
        sample = inbox.take(0.1)
        if sample is None:
            continue
        sensed = Proprioception.decode(sample.payload.to_bytes())
        publisher.put(JointCommand(robot=robot, tick=sensed.tick, joint_position=stand, joint_velocity=zeros,
                                   stiffness=ones).encode())
        answered[0] += 1
    token.undeclare()


def _stage_costs(cycles: int) -> dict[str, float]:
    """The bridge's own work per cycle without sockets or Zenoh, stage by stage (µs, p50),
    on a standing robot's packets: what its CPU share is made of."""
    import time

    from messages.runtime import percentiles
    from messages.lola import SensorPacket, pack_actuators, pack_sensors, unpack_sensors
    from robot_agent.bridge.convert import Converter
    from robot_agent.bridge.safety import Command, SafetyLayer

    stand = np.array(nao.stand_pose())
    rng = np.random.default_rng(0)
    converter, layer = Converter("red"), SafetyLayer()
    stages: dict[str, list[float]] = {name: [] for name in
                                      ("unpack", "proprioception", "encode", "safety", "actuator_packet")}
    for tick in range(cycles):
        lola = np.concatenate([stand + rng.normal(0, 1e-3, N_JOINTS), [0.0, 0.0]])
        payload = pack_sensors(SensorPacket(
            position=lola, stiffness=np.ones(25), temperature=np.full(25, 40.0), current=np.full(25, 0.3),
            status=np.zeros(25, dtype=int), battery=np.array([0.9, 0.0, -1.5, 32.0]),
            accelerometer=np.array([0.1, 0.0, -9.81]), gyroscope=rng.normal(0, 0.01, 3), angles=np.zeros(2),
            sonar=np.full(2, 5.0), fsr=np.full(8, 0.67), touch=np.zeros(14),
            robot_config=("P0000073A03S83I00011", "6.0.0", "P0000074A03S84F00006", "6.0.0")))
        t0 = time.perf_counter()
        packet = unpack_sensors(payload)
        t1 = time.perf_counter()
        sensed = converter.proprioception(packet, tick)
        t2 = time.perf_counter()
        sensed.encode()
        t3 = time.perf_counter()
        targets = layer.step(tick, converter.reading(packet), Command(tick, stand, np.ones(N_JOINTS)))
        t4 = time.perf_counter()
        pack_actuators(Converter.actuators(targets, packet, layer.state, 0.9))
        t5 = time.perf_counter()
        for name, (a, b) in zip(stages, ((t0, t1), (t1, t2), (t2, t3), (t3, t4), (t4, t5))):
            stages[name].append((b - a) * 1e6)
    costs = {name: round(percentiles(values[100:])["p50"], 1) for name, values in stages.items()}
    costs["total"] = round(sum(costs.values()), 1)
    return costs


def bench_bridge(ticks: int) -> dict:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    processes: list[subprocess.Popen] = []
    stop = threading.Event()
    answered = [0]
    with tempfile.TemporaryDirectory() as tmp:
        socket_path = str(Path(tmp) / "lola.sock")
        try:
            processes.append(start_job("router", "--listen", endpoint))
            session = open_session(load_config(CLIENT_CONFIG, connect=(endpoint,)), retry_s=20.0)
            agent = threading.Thread(target=_answer, args=(session, "red", stop, answered), daemon=True)
            agent.start()
            body = start_lola_body(SESSION, socket_path, endpoint, ticks)
            processes += body
            summary, simulated = finish_lola_body(body, ticks)
            stop.set()
            agent.join(timeout=5)
            session.close()
        finally:
            stop_jobs(processes)
    cycle = summary["cycle_ms"]
    budget = CYCLE_S * 1e3 / ATOM_SLOWDOWN
    return {
        "benchmark": "bridge",
        "ticks": ticks,
        "scenario": "lola-sim real time (12 ms), nao-bridge real time, an agent answering each tick at once",
        "cycle_ms": cycle,  # packet in -> packet out, p50 / p99 / max
        "cpu_per_cycle_ms": summary["cpu_per_cycle_ms"],
        "cycles": summary["cycles"],
        "skipped_packets": summary["interventions"]["skipped_packets"],
        "slow_cycles": summary["interventions"]["slow_cycles"],
        "late_cycles": summary["interventions"]["late_cycles"],
        "final_state": summary["final_state"],
        "answers_sent": answered[0],
        "lola_sim_missed_answers": simulated["missed"],
        "in_process_us_p50": _stage_costs(ticks),
        "atom_estimate": {"slowdown": ATOM_SLOWDOWN, "budget_ms_here": round(budget, 2),
                          "p99_ms_on_atom": round(cycle["p99"] * ATOM_SLOWDOWN, 3),
                          "cpu_per_cycle_ms_on_atom": round(summary["cpu_per_cycle_ms"] * ATOM_SLOWDOWN, 3),
                          "share_of_cycle": round(summary["cpu_per_cycle_ms"] * ATOM_SLOWDOWN / (CYCLE_S * 1e3), 3)},
        "load_average": os.getloadavg(),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "processor": platform.machine()},
    }
