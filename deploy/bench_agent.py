"""`pursuit bench agent`: the real agent's CPU per tick, all in, at a NAO's 12 ms cycle.

A router, `pursuit lola-sim` (real time: a packet every 12 ms), `pursuit nao-bridge` (real
time) and `pursuit agent --fidelity mujoco --body lola --velocity 0.1,0.15` run as processes,
the whole real-robot path on this machine. The agent reports its CPU time per tick, every
thread of the process counted (its Zenoh threads included), from its first tick to its end,
and its tick (sensors in to command out, wall time). Beside it, in this process, the same
controller (12 ms, one tick of actuation delay) steps the in-process MuJoCo walker
(`deploy.mujoco_walker`, as `pursuit bench walk` does at 10 ms) for the controller's own
tick: what the agent adds to it is the wire, the bookkeeping and the telemetry.

The robot's Atom is about three times slower per core than this machine
(`deploy.bench_bridge.ATOM_SLOWDOWN`): the target is at most 2 ms of CPU per tick here."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import tempfile
import time
from pathlib import Path

from deploy.bench_bridge import ATOM_SLOWDOWN, CLIENT_CONFIG, finish_lola_body, start_job, start_lola_body, stop_jobs
from deploy.launcher import free_port
from messages.keys import Keys
from messages.lola import CYCLE_S
from messages.runtime import percentiles
from world_sim.zenoh_session import load_config, open_session

SESSION = "bench-agent"
VELOCITY = (0.1, 0.15)
TARGET_CPU_MS = 2.0  # per tick on this machine: a sixth of the cycle on the Atom
START_S = 30.0  # s: the agent loads its robot model before the bridge starts


def _controller_tick(ticks: int) -> dict:
    """The controller alone, in-process, on the same walk at 12 ms with one tick of delay."""
    from deploy.mujoco_walker import MujocoWalker, Segment, single_robot_scenario
    from robot_agent.params import ControllerParams

    warmup = 100
    walker = MujocoWalker(single_robot_scenario(control_period_s=CYCLE_S),
                          params=ControllerParams().with_actuation_delay(1), actuation_delay=1)
    walker.run((Segment(0.0, 0.0, 0.0), Segment(0.5, *VELOCITY)), (ticks + warmup) * CYCLE_S)
    return {"controller_tick_ms": percentiles(walker.log.tick_ms[warmup:]), "fell": walker.log.fell is not None}


def _wait_for_agent(agent: subprocess.Popen, endpoint: str) -> None:
    """Until the agent's liveliness token is up (it has loaded its model and listens)."""
    session = open_session(load_config(CLIENT_CONFIG, connect=(endpoint,)), retry_s=20.0)
    try:
        key = Keys(SESSION).liveliness("agent", "red")
        give_up = time.monotonic() + START_S
        while time.monotonic() < give_up:
            if agent.poll() is not None:
                raise RuntimeError(f"the agent ended before it started:\n{agent.communicate()[1][-2000:]}")
            if any(reply.ok is not None for reply in session.liveliness().get(key, timeout=1.0)):
                return
            time.sleep(0.1)
        raise RuntimeError(f"the agent was not up within {START_S} s")
    finally:
        session.close()


def bench_agent(ticks: int) -> dict:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    processes: list[subprocess.Popen] = []
    velocity = ",".join(str(v) for v in VELOCITY)
    with tempfile.TemporaryDirectory() as tmp:
        socket_path = str(Path(tmp) / "lola.sock")
        try:
            processes.append(start_job("router", "--listen", endpoint))
            agent = start_job("agent", "--name", "red", "--role", "pursuer", "--session", SESSION, "--fidelity",
                              "mujoco", "--body", "lola", "--velocity", velocity, "--connect", endpoint)
            processes.append(agent)
            _wait_for_agent(agent, endpoint)
            body = start_lola_body(SESSION, socket_path, endpoint, ticks)
            processes += body
            bridge_summary, simulated = finish_lola_body(body, ticks)
            stop_jobs([agent])
            agent_out, agent_err = agent.communicate()
        finally:
            stop_jobs(processes)
    try:
        agent_summary = json.loads(agent_out.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError):
        raise RuntimeError(f"the agent gave no summary:\n{agent_err[-2000:]}") from None
    alone = _controller_tick(ticks)
    cpu = agent_summary["cpu_per_tick_ms"]
    return {
        "benchmark": "agent",
        "ticks": ticks,
        "scenario": (f"lola-sim real time (12 ms) -> nao-bridge -> pursuit agent --body lola --velocity {velocity}; "
                     "the controller alone in-process on the same walk"),
        "agent_cpu_per_tick_ms": cpu,  # every thread of the agent process, per tick
        "agent_tick_ms": agent_summary["tick_ms"],  # sensors in to command out, wall
        "agent_mpc_solve_ms": agent_summary["mpc_solve_ms"],
        "agent_ticks": agent_summary["ticks"],
        "controller_tick_ms": alone["controller_tick_ms"],  # in-process, as `bench walk`
        "agent_cpu_over_controller_p50": round(cpu / alone["controller_tick_ms"]["p50"], 2) if cpu else None,
        # The controller timed on its own thread inside the agent, beside the same process's
        # CPU: what the rest of the agent (messaging, Zenoh) costs, with the contention of
        # the run the same on both sides.
        "agent_controller_cpu_ms": (own := agent_summary.get("controller_cpu_ms")),
        "agent_cpu_over_own_controller": round(cpu / own, 2) if cpu and own else None,
        "target_cpu_ms": TARGET_CPU_MS,
        "within_target": cpu is not None and cpu <= TARGET_CPU_MS,
        "atom_estimate": {"slowdown": ATOM_SLOWDOWN, "cpu_per_tick_ms_on_atom": round(cpu * ATOM_SLOWDOWN, 3) if cpu else None,
                          "share_of_cycle": round(cpu * ATOM_SLOWDOWN / (CYCLE_S * 1e3), 3) if cpu else None},
        "bridge": {"late_cycles": bridge_summary["interventions"]["late_cycles"],
                   "holds": bridge_summary["interventions"]["holds"], "final_state": bridge_summary["final_state"],
                   "cycle_ms": bridge_summary["cycle_ms"]},
        "lola_sim": {"fell": simulated["fell"], "missed_answers": simulated["missed"],
                     "cop_inside_fraction": simulated["cop_inside_fraction"]},
        "load_average": os.getloadavg(),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "processor": platform.machine()},
    }


__all__ = ["bench_agent"]
