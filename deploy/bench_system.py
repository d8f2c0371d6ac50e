"""`pursuit bench system`: the distributed runtime end to end, real processes over Zenoh on
loopback (router, world, one agent per robot and the recorder, as `pursuit run` starts them).

- World→agent→world tick latency: the world's own lockstep measurement (per robot, from
  opening a tick, i.e. just before publishing the proprioception, to that robot's on-time
  command), pooled over the robots of the two-robot unicycle run. It holds the agent's
  tick up to its command (`agent_tick_ms`); the sensing queries are not in it unless their
  answers come late: an agent asks them at tick k after sending its command and uses the
  answers from tick k+1, waiting then only for answers still on their way (see
  robot_agent.process). Beside it the bare transport (`transport_echo_ms`): the same two
  messages echoed with no controller in between, client → router → client → router →
  client (star, secure and open) and peer → peer → peer, each back to back and paced at the
  control period.
  The paced figure is the floor of a real-time run's round trip on this machine: between
  ticks every thread on the path sleeps, and waking each costs (on a virtual machine, a
  halted virtual CPU must be woken by the host).
- CPU per tick of every process of a run (`cpu_ms_per_tick`: user + system time of the
  whole process, all its threads, between the first and the last world state, divided by
  the ticks stepped; read from /proc while the run goes on, so Linux only; null elsewhere):
  what the world, the agents, the router, the recorder and the launcher cost beside the
  controller and the physics.
- What security costs: the runs are in the default secure star (user/password per process,
  access control at the router); the two-robot unicycle and mujoco runs again in the open
  star (`--topology open-star`: the same star, no authentication, no access control) and
  with every process a peer (`--topology peer`: found through the router, then talking
  directly; faster, and open), side by side in one benchmark.
- Real-time factor of lockstep runs with the recorder: two robots at every fidelity
  (`unicycle`; `lip`, the agent running the whole gait core while the world integrates
  the LIP and places the feet; `mujoco`, two walking NAOs), and four and eight robots
  (lip) on generated scenarios: roles alternate pursuer / evader, positions evenly on a
  circle, each facing the centre. Every result says its fidelity.
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from deploy.paths import REPO, SCENARIO_DIR
from messages.angles import wrap_angle
from messages.runtime import MSGPACK, percentiles

OPEN_SCENARIO = SCENARIO_DIR / "open.toml"
DEFAULT_DURATION_S = 10.0
ECHO_SAMPLES = 2000
CONTROL_PERIOD_S = 0.01


def circle_scenario(n: int, duration_s: float, seed: int = 1) -> str:
    """A scenario file's text (the schema of deploy/scenarios/open.toml) with ``n`` robots
    evenly on a circle facing its centre, roles alternating pursuer, evader; no obstacles.
    The radius keeps neighbours 1.9 m apart (more than the 1 m safety radius)."""
    if n < 2 or n % 2:
        raise ValueError("n must be even and at least 2")
    radius = max(1.2, 1.9 / (2 * math.sin(math.pi / n)))
    lines = [f'name = "circle{n}"', f'description = "{n} robots on a circle of {radius:.2f} m, roles alternating"',
             f"duration_s = {duration_s!r}", f"seed = {seed}", "capture_radius_m = 0.35", "control_period_s = 0.01", ""]
    for i in range(n):
        angle = 2 * math.pi * i / n
        role = "pursuer" if i % 2 == 0 else "evader"
        yaw = wrap_angle(angle + math.pi)
        lines += ["[[robots]]", f'name = "{role[0]}{i}"', f'role = "{role}"', f"x = {radius * math.cos(angle)!r}",
                  f"y = {radius * math.sin(angle)!r}", f"yaw = {yaw!r}", ""]
    lines += ["[sensing]", "field_of_view_rad = 6.283185307179586", "max_range_m = 1.5", "",
              "[controller]", "velocity = { v_bar = 0.1, k = 0.2 }", ""]
    return "\n".join(lines)


def _pooled(entries: list[dict[str, float] | None]) -> dict[str, float] | None:
    """Several robots' timings ({"p50", "p99", "max"} each, None for a robot without
    samples) as one: the mean of their p50s, the largest p99 and max."""
    present = [entry for entry in entries if entry]
    if not present:
        return None
    return {"p50": round(float(np.mean([e["p50"] for e in present])), 4),
            "p99": max(e["p99"] for e in present), "max": max(e["max"] for e in present)}


CPU_SAMPLE_S = 0.02
THREAD_SAMPLE_EVERY = 25  # CPU samples per sample of every thread


def _stat_cpu_s(path: str) -> tuple[str, float] | None:
    """A /proc `stat` file's command name and user + system CPU seconds; None once it is gone."""
    try:
        with open(path) as stat:
            text = stat.read()
    except OSError:
        return None
    fields = text.rsplit(")", 1)[1].split()
    return text[text.index("(") + 1:text.rindex(")")], (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _process_cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of a live process (all its threads), from /proc."""
    read = _stat_cpu_s(f"/proc/{pid}/stat")
    return None if read is None else read[1]


def _threads_cpu_s(pid: int) -> dict[str, float]:
    """A live process's CPU seconds per thread name (digits dropped, so that a pool's
    threads add up: "rx-0", "rx-1" → "rx-"), from /proc; empty once it has exited."""
    groups: dict[str, float] = {}
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return groups
    for task in tasks:
        read = _stat_cpu_s(f"/proc/{pid}/task/{task}/stat")
        if read is None:  # the thread has ended
            continue
        name = read[0].rstrip("0123456789") or "?"
        groups[name] = groups.get(name, 0.0) + read[1]
    return groups


class LauncherSampler:
    """A thread that calls `sample` every ``period_s`` while a launcher's run goes on (from
    ``with`` to its end); what to read of the children is the subclass's."""

    def __init__(self, launcher: Any, period_s: float) -> None:
        self.launcher = launcher
        self.period_s = period_s
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name=type(self).__name__)

    def __enter__(self) -> Any:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._done.set()
        self._thread.join(5.0)

    def _run(self) -> None:
        while not self._done.is_set() and not self.launcher.ended.is_set():
            self.sample()
            self._done.wait(self.period_s)

    def sample(self) -> None:
        raise NotImplementedError


class _CpuMeter(LauncherSampler):
    """Samples every child's CPU (and the launcher's own) while a run goes on: the figures
    at the start event and the last ones before the end event (a process's CPU cannot be
    read once it has exited)."""

    def __init__(self, launcher: Any) -> None:
        super().__init__(launcher, CPU_SAMPLE_S)
        self.first: dict[str, float] = {}
        self.last: dict[str, float] = {}
        self.first_threads: dict[str, dict[str, float]] = {}
        self._samples = 0
        self.last_threads: dict[str, dict[str, float]] = {}

    def sample(self) -> None:
        launcher = self.launcher
        pids = {name: child.pid for name, child in list(launcher.children.items())}
        snapshot = {name: _process_cpu_s(pid) for name, pid in pids.items()}
        # The launcher runs in this process: its CPU without this sampling thread's own.
        snapshot["launcher"] = time.process_time() - time.thread_time()
        snapshot = {name: value for name, value in snapshot.items() if value is not None}
        if launcher.started_at is None:
            return
        self._samples += 1
        # Every thread's file is many reads: at a lower rate, so that the meter (in the
        # launcher's process) does not weigh on the launcher's own figure.
        if not self.first or self._samples % THREAD_SAMPLE_EVERY == 0:
            threads = {name: _threads_cpu_s(pid) for name, pid in [*pids.items(), ("launcher", os.getpid())]}
            threads = {name: groups for name, groups in threads.items() if groups}
            if not self.first_threads:
                self.first_threads = threads
            self.last_threads = threads
        if not self.first:
            self.first = snapshot
        self.last = snapshot

    def threads_per_tick_ms(self, ticks: float) -> dict[str, dict[str, float]] | None:
        """Per process, its threads' CPU per tick grouped by thread name (Zenoh's runtime
        threads are named by their pool: rx, tx, net, acc, app; Python's by their own)."""
        if not ticks or not self.first_threads:
            return None
        out = {}
        for name, last in self.last_threads.items():
            first = self.first_threads.get(name, {})
            spent = {group: round(1e3 * (value - first.get(group, 0.0)) / ticks, 3) for group, value in last.items()}
            out[name] = dict(sorted(((g, v) for g, v in spent.items() if v >= 0.005), key=lambda item: -item[1]))
        return out

    def per_tick_ms(self, ticks: float) -> dict[str, float] | None:
        if not ticks or not self.first or not os.path.exists("/proc/self/stat"):
            return None
        return {name: round(1e3 * (value - self.first[name]) / ticks, 3)
                for name, value in self.last.items() if name in self.first}


def system_run(scenario_path: Path, fidelity: str, out: Path, duration_s: float, topology: str = "star",
               record: bool = True) -> dict[str, Any]:
    """One lockstep `pursuit run` (with the recorder unless ``record`` is false); the
    figures of its summary, and the CPU per tick of each of its processes."""
    from deploy.launcher import RunOptions, Launcher
    from world_sim.scenario import load_scenario

    scenario = load_scenario(scenario_path).with_duration(duration_s)
    options = RunOptions(scenario=scenario, scenario_path=scenario_path.resolve(), fidelity=fidelity, out=out,
                         clock="lockstep", progress=None, record=record, topology=topology)
    load_before = os.getloadavg()[0]
    started = time.monotonic()
    launcher = Launcher(options)
    with _CpuMeter(launcher) as meter:
        summary = launcher.run()
    robots = summary["robots"]
    return {
        "scenario": scenario.name, "robots": len(robots), "fidelity": fidelity, "clock": "lockstep", "recorder": record,
        "topology": topology,
        "end": summary.get("end"), "failure": summary.get("failure"),
        "sim_time_s": summary.get("sim_time_s"), "wall_time_s": summary.get("wall_time_s"),
        "real_time_factor": summary.get("real_time_factor"),
        "tick_latency_ms": _pooled([robot.get("round_trip_ms") for robot in robots.values()]),
        "agent_tick_ms": _pooled([robot.get("tick_ms") for robot in robots.values()]),
        "world_tick_cost_ms": (summary.get("world") or {}).get("tick_cost_ms"),
        "cpu_ms_per_tick": (cpu := meter.per_tick_ms(round((summary.get("sim_time_s") or 0.0) / scenario.control_period_s))),
        "cpu_ms_per_tick_by_thread": meter.threads_per_tick_ms(round((summary.get("sim_time_s") or 0.0)
                                                                     / scenario.control_period_s)),
        **overhead(cpu, summary),
        "late_commands": sum(robot.get("late_commands") or 0 for robot in robots.values()),
        "missed_commands": sum(robot.get("missed_commands") or 0 for robot in robots.values()),
        "recording_bytes": (out / "session.rrd").stat().st_size if (out / "session.rrd").exists() else None,
        "launcher_wall_s": round(time.monotonic() - started, 2),
        "load_average_before": round(load_before, 2),
    }


def transport_echo(samples: int = ECHO_SAMPLES, topology: str = "star", pause_s: float = 0.0) -> dict[str, Any]:
    """A tick's two messages through Zenoh on loopback, nothing else: this process
    publishes a TemplateSensors on sensors/red, an echo session (a thread here) answers with
    a BodyVelocityCommand on command/red. ``topology`` as in a run: "star", both sessions
    clients of a `pursuit router` process, as the world and red's agent with their own
    credentials and the router's access rules; "open-star", the same without them; "peer",
    peers that found each other through the router and talk directly. ``pause_s`` between round trips: 0, back to back (every thread on
    the path stays awake); the control period, as a real-time run sends them, when the
    threads and the CPUs go idle between ticks and each hop pays a wake-up. Round trip per
    message, after 100 unmeasured ones."""
    import zenoh

    from deploy.access.credentials import make_credentials
    from deploy.launcher import OPEN_TOPOLOGY_CONFIGS, SECURE_TOPOLOGY, free_port
    from messages.keys import Keys
    from messages.template import BodyVelocityCommand, TemplateSensors
    from world_sim.zenoh_session import load_config, open_session

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    keys = Keys("bench-echo")
    credentials = tempfile.TemporaryDirectory(prefix="bench-echo-")
    if topology == SECURE_TOPOLOGY:
        made = make_credentials(Path(credentials.name) / "credentials", keys.session, ["red"], listen=[endpoint],
                                connect=[endpoint])
        router_config, world_config, agent_config = made.router, made.client("world"), made.client("agent-red")
    else:
        router_config, world_config = OPEN_TOPOLOGY_CONFIGS[topology]
        agent_config = world_config
    router = subprocess.Popen([sys.executable, "-m", "deploy.cli", "router", "--config", str(router_config),
                               "--listen", endpoint], cwd=REPO,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    fast = dict(encoding=MSGPACK, congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.REAL_TIME, express=True)
    world = agent = None
    try:
        world = open_session(load_config(world_config, connect=[endpoint]), retry_s=20.0)
        agent = open_session(load_config(agent_config, connect=[endpoint]), retry_s=20.0)
        to_world = agent.declare_publisher(keys.command("red"), **fast)

        def on_sensors(sample: zenoh.Sample) -> None:
            sensed = TemplateSensors.decode(sample.payload.to_bytes())
            to_world.put(BodyVelocityCommand(robot="red", tick=sensed.tick, v=0.1, omega=0.0).encode())

        answered = threading.Event()
        last = [-1]

        def on_command(sample: zenoh.Sample) -> None:
            last[0] = BodyVelocityCommand.decode(sample.payload.to_bytes()).tick
            answered.set()

        held = [agent.declare_subscriber(keys.sensors("red"), on_sensors),  # noqa: F841
                world.declare_subscriber(keys.command("red"), on_command)]
        to_agent = world.declare_publisher(keys.sensors("red"), **fast)
        time.sleep(1.0 if topology == "peer" else 0.5)  # the declarations (and the peers' links) are up
        round_trips, lost = [], 0
        for tick in range(samples + 100):
            answered.clear()
            message = TemplateSensors(robot="red", tick=tick, time=tick * 0.01, fidelity="unicycle",
                                      pose=np.zeros(3), v=0.0, omega=0.0).encode()
            if pause_s:
                time.sleep(pause_s)
            t0 = time.perf_counter()
            to_agent.put(message)
            if not answered.wait(0.5) or last[0] != tick:
                lost += 1
                continue
            if tick >= 100:
                round_trips.append((time.perf_counter() - t0) * 1e3)
        path = ("peer -> peer -> peer" if topology == "peer" else "client -> router -> client -> router -> client"
                + (", user/password and access control" if topology == SECURE_TOPOLOGY else ", open"))
        return {"samples": len(round_trips), "lost": lost, **(percentiles(round_trips) or {}),
                "pause_ms": round(pause_s * 1e3, 3), "path": path + ", both ends in this process"}
    finally:
        for session in (world, agent):
            if session is not None:
                session.close()
        router.terminate()
        try:
            router.wait(5)
        except subprocess.TimeoutExpired:
            os.killpg(router.pid, 9)
            router.wait()
        credentials.cleanup()


def transport_echoes(samples: int = ECHO_SAMPLES) -> dict[str, Any]:
    """The echo every way (secure star, open star, peer), back to back and one per control
    period."""
    from deploy.launcher import TOPOLOGIES

    return {f"{topology.replace('-', '_')}_{'paced' if pause else 'back_to_back'}": transport_echo(samples, topology, pause)
            for topology in TOPOLOGIES for pause in (0.0, CONTROL_PERIOD_S)}


def overhead(cpu: dict[str, float] | None, summary: dict[str, Any]) -> dict[str, Any]:
    """The runtime's cost against the control's: every process's CPU per tick over the
    controllers' and the physics' own (each timed on its thread in the same run), and each
    agent's process CPU over its controller's."""
    controllers = {name: (robot.get("agent") or {}).get("controller_cpu_ms") for name, robot in summary["robots"].items()}
    physics = (summary.get("world") or {}).get("physics_cpu_ms")
    if not cpu or physics is None or any(value is None for value in controllers.values()):
        return {"control_cpu_ms": None, "runtime_over_control": None, "agent_over_controller": None}
    control = sum(controllers.values()) + physics
    return {
        "control_cpu_ms": {"controllers": controllers, "physics": physics, "total": round(control, 3)},
        "runtime_over_control": round(sum(cpu.values()) / control, 3) if control > 0 else None,
        "agent_over_controller": {name: round(cpu[f"agent-{name}"] / ms, 3) if ms and f"agent-{name}" in cpu else None
                                  for name, ms in controllers.items()},
    }


def _run_name(run: dict[str, Any]) -> str:
    """``unicycle_2_robots``, with ``_open_star`` or ``_peer`` for the open topologies."""
    suffix = "" if run["topology"] == "star" else "_" + run["topology"].replace("-", "_")
    return f"{run['fidelity']}_{run['robots']}_robots{suffix}"


def bench_system(ticks: int) -> dict[str, Any]:
    """``ticks`` is the simulated length of each run in control ticks, capped at 1000 (10 s),
    so the whole benchmark stays around two minutes on two cores."""
    duration_s = min(ticks, round(DEFAULT_DURATION_S / 0.01)) * 0.01
    started = time.monotonic()
    load_start = os.getloadavg()
    runs = []
    with tempfile.TemporaryDirectory(prefix="bench-system-") as tmp:
        tmp_path = Path(tmp)
        echo = transport_echoes(ECHO_SAMPLES // 4)
        plan = [("unicycle", 2, OPEN_SCENARIO, "star"), ("unicycle", 2, OPEN_SCENARIO, "open-star"),
                ("unicycle", 2, OPEN_SCENARIO, "peer"), ("lip", 2, OPEN_SCENARIO, "star"),
                ("mujoco", 2, OPEN_SCENARIO, "star"), ("mujoco", 2, OPEN_SCENARIO, "open-star"),
                ("mujoco", 2, OPEN_SCENARIO, "peer")]
        for n in (4, 8):
            path = tmp_path / f"circle{n}.toml"
            path.write_text(circle_scenario(n, duration_s))
            plan.append(("lip", n, path, "star"))
        for fidelity, n, path, topology in plan:
            runs.append(system_run(path, fidelity, tmp_path / f"{fidelity}-{n}-{topology}", duration_s, topology))
    two = {r["topology"]: r for r in runs if r["fidelity"] == "unicycle" and r["robots"] == 2}
    return {
        "benchmark": "system",
        "fidelity": "unicycle, lip and mujoco (see each run)",
        "clock": "lockstep", "duration_s": duration_s, "recorder": True, "topology": "star: every process a client "
        "of one router on loopback, with its own user/password, under the router's access control",
        "tick_latency_ms": {**(two["star"]["tick_latency_ms"] or {}),
                            "from": "world's lockstep round trip, unicycle, 2 robots", "fidelity": "unicycle"},
        "tick_latency_ms_open_star": {**(two["open-star"]["tick_latency_ms"] or {}),
                                      "from": "the same, open star (no authentication, no access control)"},
        "tick_latency_ms_peer": {**(two["peer"]["tick_latency_ms"] or {}), "from": "the same, every process a peer"},
        "transport_echo_ms": echo,
        "real_time_factor": {_run_name(r): r["real_time_factor"] for r in runs},
        # Every process's CPU per tick over the controllers' and the physics' own, in each run.
        "runtime_over_control": {_run_name(r): r["runtime_over_control"] for r in runs},
        "agent_over_controller": {_run_name(r): r["agent_over_controller"] for r in runs},
        "runs": runs,
        "targets": {"tick_latency_p50_ms": 0.3, "two_robot_real_time_factor": 3.0, "runtime_over_control": 1.6,
                    "agent_over_controller": 1.3, "for": "mujoco_2_robots"},
        "wall_s": round(time.monotonic() - started, 1),
        "load_average": {"start": [round(v, 2) for v in load_start], "end": [round(v, 2) for v in os.getloadavg()]},
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "processor": platform.machine()},
    }


def bench_latency(duration_s: float = DEFAULT_DURATION_S, runs: int = 1) -> dict[str, Any]:
    """Only the latency part: the bare transport, then ``runs`` rounds of two-robot unicycle
    lockstep runs with the recorder (about 10 s each), a secure star, an open star and a peer
    one per round, alternating so that all see the same load; each with its own load average."""
    from deploy.launcher import TOPOLOGIES

    started = time.monotonic()
    echo = transport_echoes(ECHO_SAMPLES // 4)
    results = []
    with tempfile.TemporaryDirectory(prefix="bench-latency-") as tmp:
        for i in range(runs):
            for topology in TOPOLOGIES:
                results.append(system_run(OPEN_SCENARIO, "unicycle", Path(tmp) / f"unicycle-{topology}-{i}",
                                          duration_s, topology))
    return {"benchmark": "system latency", "transport_echo_ms": echo,
            "runs": [{key: r[key] for key in ("topology", "tick_latency_ms", "agent_tick_ms", "world_tick_cost_ms",
                                              "cpu_ms_per_tick", "real_time_factor", "late_commands",
                                              "missed_commands", "load_average_before")} for r in results],
            "wall_s": round(time.monotonic() - started, 1)}


if __name__ == "__main__":
    # python -m deploy.bench_system [TICKS]    the whole benchmark
    # python -m deploy.bench_system latency [RUNS]    only the transport and the tick latency
    if len(sys.argv) > 1 and sys.argv[1] == "latency":
        print(json.dumps(bench_latency(runs=int(sys.argv[2]) if len(sys.argv) > 2 else 1), indent=2))
    else:
        print(json.dumps(bench_system(int(sys.argv[1]) if len(sys.argv) > 1 else 1000), indent=2))
