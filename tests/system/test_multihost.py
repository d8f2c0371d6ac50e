"""Several hosts: router, world and each agent in their own network namespace, joined by
veth pairs to a bridge in the router's namespace (10.200.0.0/24, addresses that exist only
inside those namespaces), every process a client of the router in the secure multi-host
layout: mutual TLS, user/password and access control, with the configs `pursuit
credentials --tls --hosts 10.200.0.1,127.0.0.1` writes (deploy/zenoh/README.md). A
lockstep run there must give the same trajectories as the same processes on loopback (over
TLS too), and a run must survive one host cut off for 2 s (its veth down, then up).

    ns <p>r   router (tls/0.0.0.0:7447), bridge br0 10.200.0.1/24,
              and the observer (this file run as a script: it records the world state)
    ns <p>h2  world     eth0 10.200.0.2/24 ── veth ── v2 on br0
    ns <p>h3  agent red eth0 10.200.0.3/24 ── veth ── v3 on br0
    ns <p>h4  agent blue ...

Nothing is created in the test's own namespace: the veths are made inside the router's
namespace with their peer sent straight into the host's. Needs root (CAP_SYS_ADMIN) and a
kernel with network namespaces, veth and bridge; skipped with the reason otherwise. The
namespaces (and with them the veths and the bridge) are deleted in the teardown, after
every process started here has been killed by its process group.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:  # when run as a script (the observer)
    sys.path.insert(0, str(REPO))

ROUTER_PORT = 7447  # `pursuit credentials`' default port
SUBNET = "10.200.0"
ROUTER_NAMES = (f"{SUBNET}.1", "127.0.0.1")  # how the hosts and the loopback run reach the router
DURATIONS_S = {"unicycle": 8.0, "lip": 3.0}
SEED = 4
# Deterministic agents in lockstep: the same commands tick by tick, so the same floats.
# A tolerance only guards against printing/rounding; any real divergence is far larger.
POSE_TOLERANCE = 1e-9
# A missed lockstep deadline makes the world hold the last command: a different run. On
# two shared cores an agent's tick (first OSQP set-ups, a busy neighbour) can exceed the
# default 100 ms, so the test gives every tick 5 s; it measures sameness, not speed.
DEADLINE_MS = 5000.0


# --- the observer (runs as `python tests/system/test_multihost.py observe ...`) ------------------

def observe(config: Path, session_name: str, out: Path, timeout_s: float) -> int:
    """Record every robot's planar pose per tick of the world state until the episode's end
    event; write {"ticks": {tick: {robot: [x, y, yaw]}}, "end": detail} to ``out``."""
    import math
    import threading

    import zenoh

    from messages.keys import Keys
    from messages.world import EpisodeEvent, WorldState
    from world_sim.zenoh_session import load_config, open_session

    keys = Keys(session_name)
    poses: dict[int, dict[str, list[float]]] = {}
    ended = threading.Event()
    end: dict[str, object] = {}

    def on_state(sample: zenoh.Sample) -> None:
        state = WorldState.decode(sample.payload.to_bytes())
        entry = {}
        for robot in state.robots:
            x, y, _, qw, qx, qy, qz = (float(v) for v in robot.base_pose)
            entry[robot.name] = [x, y, math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))]
        poses[state.tick] = entry

    def on_event(sample: zenoh.Sample) -> None:
        event = EpisodeEvent.decode(sample.payload.to_bytes())
        if event.kind == "end":
            end.update(tick=event.tick, detail=event.detail)
            ended.set()

    session = open_session(load_config(config), retry_s=20.0)
    try:
        held = [session.declare_subscriber(keys.world_state(), on_state),  # noqa: F841
                session.declare_subscriber(keys.world_events(), on_event)]
        print("ready", flush=True)
        ok = ended.wait(timeout_s)
        time.sleep(0.3)  # the last states may trail the end event
    finally:
        session.close()
    out.write_text(json.dumps({"ticks": {str(t): p for t, p in sorted(poses.items())}, "end": end}))
    return 0 if ok else 1


# --- the test ----------------------------------------------------------------------------------

def _ip(*args: str, ns: str | None = None) -> subprocess.CompletedProcess:
    argv = ["ip", *(["netns", "exec", ns, "ip"] if ns else []), *args]
    return subprocess.run(argv, capture_output=True, text=True, timeout=10)


class Hosts:
    """The namespaces of one test: `add` them, `run` commands in them, `close` deletes all."""

    def __init__(self, prefix: str) -> None:
        self.prefix = prefix
        self.router = f"{prefix}r"
        self.namespaces: list[str] = []
        self.processes: list[subprocess.Popen] = []

    def check(self, result: subprocess.CompletedProcess, what: str) -> None:
        if result.returncode != 0:
            raise RuntimeError(f"{what}: {result.stderr.strip() or result.stdout.strip()}")

    def build(self, n_hosts: int) -> list[str]:
        """The router's namespace with the bridge, and hosts 2..n_hosts+1; their namespaces."""
        self.check(_ip("netns", "add", self.router), f"ip netns add {self.router}")
        self.namespaces.append(self.router)
        r = self.router
        for args in (("link", "set", "lo", "up"), ("link", "add", "br0", "type", "bridge"),
                     ("addr", "add", f"{SUBNET}.1/24", "dev", "br0"), ("link", "set", "br0", "up")):
            self.check(_ip(*args, ns=r), f"ip {' '.join(args)} in {r}")
        hosts = []
        for i in range(2, n_hosts + 2):
            ns = f"{self.prefix}h{i}"
            self.check(_ip("netns", "add", ns), f"ip netns add {ns}")
            self.namespaces.append(ns)
            self.check(_ip("link", "add", f"v{i}", "type", "veth", "peer", "name", "eth0", "netns", ns, ns=r),
                       f"veth v{i} to {ns}")
            for args, where in ((("link", "set", f"v{i}", "master", "br0"), r), (("link", "set", f"v{i}", "up"), r),
                                (("link", "set", "lo", "up"), ns), (("addr", "add", f"{SUBNET}.{i}/24", "dev", "eth0"), ns),
                                (("link", "set", "eth0", "up"), ns)):
                self.check(_ip(*args, ns=where), f"ip {' '.join(args)} in {where}")
            hosts.append(ns)
        return hosts

    def close(self) -> None:
        for process in self.processes:
            if process.poll() is None:
                try:
                    os.killpg(process.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            try:
                process.wait(5)
            except subprocess.TimeoutExpired:
                pass
        for ns in reversed(self.namespaces):  # the veths and the bridge go with them
            _ip("netns", "del", ns)
        self.namespaces.clear()


def end_all(hosts: Hosts, processes: list[subprocess.Popen]) -> None:
    """The namespaces deleted, and every process started here killed by its group."""
    hosts.close()
    for process in processes:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(5)


def spawn(processes: list[subprocess.Popen], ns: str | None, argv: list[str], log: Path) -> subprocess.Popen:
    wrapper = ["ip", "netns", "exec", ns] if ns else []  # `ip netns exec` execs: the pid is python's
    with open(log.with_suffix(".out"), "w") as out, open(log.with_suffix(".log"), "w") as err:
        process = subprocess.Popen([*wrapper, *argv], cwd=REPO, stdout=out, stderr=err, stdin=subprocess.DEVNULL,
                                   start_new_session=True)
    processes.append(process)
    return process


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "deploy.cli", *args]


def scenario_file(tmp: Path) -> Path:
    """The open scenario with measurement noise (seeded per robot, tick and kind, so the
    answers do not depend on the order the agents ask in)."""
    text = (REPO / "deploy" / "scenarios" / "open.toml").read_text()
    for key, value in (("bearing_noise_std_rad", 0.02), ("range_noise_std_m", 0.01)):
        text, replaced = re.subn(rf"^{key} = .*$", f"{key} = {value}", text, flags=re.MULTILINE)
        assert replaced == 1, f"open.toml no longer has one {key} line to set"
    path = tmp / "open-noisy.toml"
    path.write_text(text)
    return path


def session_run(out: Path, scenario: Path, fidelity: str, duration_s: float, *, router_ns: str | None, world_ns: str | None,
                agent_ns: dict[str, str | None], router_listen: str | None, connect: str,
                processes: list[subprocess.Popen], timeout_s: float = 60.0, deadline_ms: float = DEADLINE_MS,
                while_running=None, record: bool = False) -> dict:
    """Router, observer, world and agents as separate processes (each in its namespace when
    given), lockstep; the world's summary, the agents' summaries and the observed poses.
    ``while_running(out)``, if given, is called once they are all started. ``record``: a
    recorder on the router's host too, writing ``out/session.rrd`` (stopped once the world
    has ended; the world waits for it before its first tick)."""
    from deploy.access.credentials import make_credentials
    from deploy.toml_writer import toml_text
    from world_sim.scenario import load_scenario

    spec = load_scenario(scenario)
    out.mkdir(parents=True, exist_ok=True)
    params = out / "controller.toml"
    params.write_text(toml_text(dict(spec.controller)))
    session = f"mh{out.name}{os.getpid() % 10000}"
    credentials = make_credentials(out / "credentials", session, [r.name for r in spec.robots], tls_hosts=ROUTER_NAMES,
                                   listen=[router_listen] if router_listen else [], connect=[connect])
    spawn(processes, router_ns, cli("router", "--config", str(credentials.router)), out / "router")
    # The observer reads the ground truth: with the recorder's credentials, its only reader.
    observer = spawn(processes, router_ns, [sys.executable, __file__, "observe", "--config",
                                            str(credentials.client("recorder")), "--session", session,
                                            "--out", str(out / "poses.json")], out / "observer")
    recorder = None
    if record:
        recorder = spawn(processes, router_ns, cli("record", "--config", str(credentials.client("recorder")),
                                                   "--session", session, "--out", str(out / "session.rrd"),
                                                   "--scenario", str(scenario)), out / "recorder")
    world = spawn(processes, world_ns, cli("world", "--scenario", str(scenario), "--session", session,
                                           "--config", str(credentials.client("world")),
                                           "--fidelity", fidelity, "--lockstep", "--seed", str(SEED),
                                           "--duration", repr(duration_s), "--wait-agents", "30",
                                           "--deadline-ms", repr(deadline_ms), *(["--wait-recorder"] if record else [])),
                  out / "world")
    agents = {}
    for robot in spec.robots:
        agents[robot.name] = spawn(processes, agent_ns[robot.name], cli(
            "agent", "--name", robot.name, "--role", robot.role, "--session", session,
            "--config", str(credentials.client(f"agent-{robot.name}")),
            "--fidelity", fidelity, "--params", str(params), "--control-period", repr(spec.control_period_s)),
            out / f"agent-{robot.name}")
    if while_running is not None:
        while_running(out)
    deadline = time.monotonic() + timeout_s
    for name, process in [("world", world), *agents.items(), ("observer", observer)]:
        try:
            process.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            tails = {p: (out / f"{p}.log").read_text()[-1500:] for p in ("world", "router", "observer")}
            raise AssertionError(f"{name} did not finish in {timeout_s} s: {tails}") from None
        log = out / f"{name if name in ('world', 'observer') else 'agent-' + name}.log"
        assert process.returncode == 0, f"{name} exited with {process.returncode}: {log.read_text()[-2000:]}"
    if recorder is not None:
        os.killpg(recorder.pid, signal.SIGTERM)
        assert recorder.wait(60) == 0, (out / "recorder.log").read_text()[-2000:]

    router_log = (out / "router.log").read_text()
    assert "listening on [\"tls/" in router_log and "OPEN" not in router_log, router_log[-2000:]

    def last_json(name: str) -> dict:
        return json.loads((out / f"{name}.out").read_text().strip().splitlines()[-1])

    return {"world": last_json("world"), "agents": {r: last_json(f"agent-{r}") for r in agents},
            "poses": json.loads((out / "poses.json").read_text())}


@pytest.mark.parametrize("fidelity", ["unicycle", "lip"])
def test_a_lockstep_run_across_namespaces_matches_the_loopback_run(tmp_path, fidelity):

    if os.geteuid() != 0:
        pytest.skip("network namespaces need root (ip netns add)")
    if subprocess.run(["which", "ip"], capture_output=True).returncode != 0:
        pytest.skip("no `ip` command (iproute2)")
    scenario = scenario_file(tmp_path)
    duration_s = DURATIONS_S[fidelity]
    hosts = Hosts(f"pm{os.getpid() % 100000}")
    processes: list[subprocess.Popen] = []
    try:
        try:
            world_ns, red_ns, blue_ns = hosts.build(3)
        except RuntimeError as exc:
            pytest.skip(f"the kernel or permissions refuse the namespaces: {exc}")
        # The wiring first: a host reaches the router's address, the router a host's.
        ping = subprocess.run(["ip", "netns", "exec", world_ns, "ping", "-c", "1", "-W", "2", f"{SUBNET}.1"],
                              capture_output=True, text=True)
        if ping.returncode != 0 and "exec of" not in ping.stderr:  # no ping binary: the run will tell
            pytest.fail(f"no route from {world_ns} to {SUBNET}.1: {ping.stdout} {ping.stderr}")
        remote = session_run(tmp_path / "netns", scenario, fidelity, duration_s, router_ns=hosts.router, world_ns=world_ns,
                             agent_ns={"red": red_ns, "blue": blue_ns}, router_listen=None,
                             connect=f"tls/{SUBNET}.1:{ROUTER_PORT}", processes=processes)
        from deploy.launcher import free_port

        port = free_port()
        local = session_run(tmp_path / "loopback", scenario, fidelity, duration_s, router_ns=None, world_ns=None,
                            agent_ns={"red": None, "blue": None}, router_listen=f"tls/127.0.0.1:{port}",
                            connect=f"tls/127.0.0.1:{port}", processes=processes)
    finally:
        end_all(hosts, processes)
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert hosts.prefix not in listed, listed

    n_ticks = round(duration_s / 0.01)
    for run in (remote, local):
        world = run["world"]
        assert world["end"] == "duration" and world["last_tick"] == n_ticks, world
        for robot, counts in world["commands"].items():
            # Lockstep with every answer on time: the precondition of identical runs.
            assert counts["on_time"] == n_ticks and counts["late"] == 0 and counts["missed"] == 0, (robot, counts)
        for agent in run["agents"].values():
            assert agent["ticks"] == n_ticks and agent["dropped"] == {}, agent
        assert run["poses"]["end"]["tick"] == n_ticks
    a, b = remote["poses"]["ticks"], local["poses"]["ticks"]
    common = sorted(set(a) & set(b), key=int)
    assert str(n_ticks) in common and len(common) > 0.9 * n_ticks, (len(a), len(b))
    worst = 0.0
    for tick in common:
        for robot, pose in a[tick].items():
            worst = max(worst, max(abs(p - q) for p, q in zip(pose, b[tick][robot])))
    assert worst <= POSE_TOLERANCE, f"trajectories differ by up to {worst}"
    final = a[str(n_ticks)]
    # The robots moved: the comparison is not of two standing starts.
    start = a[common[0]]
    assert max(abs(final[r][0] - start[r][0]) + abs(final[r][1] - start[r][1]) for r in final) > 0.1
    print(f"\nmulti-host {fidelity}: {len(common)} ticks compared, largest pose difference {worst:g}; final {final}; "
          f"round trip netns {remote['world']['commands']['red'].get('round_trip_ms')} "
          f"loopback {local['world']['commands']['red'].get('round_trip_ms')}")


PARTITION_S = 2.0


def test_a_two_second_partition_between_hosts_is_survived(tmp_path):
    """Red's host cut off from the router (its veth taken down) for 2 s mid-run, the default
    100 ms deadline: no process crashes or leaves, the world steps on without red (its
    missed ticks are deadline misses, which the world reports as events), and once the
    link is up again red's agent answers on time to the end of the episode."""
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root (ip netns add)")
    if subprocess.run(["which", "ip"], capture_output=True).returncode != 0:
        pytest.skip("no `ip` command (iproute2)")
    hosts = Hosts(f"pp{os.getpid() % 100000}")
    processes: list[subprocess.Popen] = []
    cut: dict[str, float] = {}

    def partition(out: Path) -> None:
        world_log = out / "world.log"
        give_up = time.monotonic() + 60.0
        while not (world_log.exists() and "start at tick 0" in world_log.read_text()):
            assert time.monotonic() < give_up, "the episode did not start"
            time.sleep(0.05)
        time.sleep(1.0)
        hosts.check(_ip("link", "set", "v3", "down", ns=hosts.router), "veth v3 down")
        cut["down"] = time.monotonic()
        time.sleep(PARTITION_S)
        hosts.check(_ip("link", "set", "v3", "up", ns=hosts.router), "veth v3 up")
        cut["up"] = time.monotonic()

    duration_s = 15.0
    try:
        try:
            world_ns, red_ns, blue_ns = hosts.build(3)
        except RuntimeError as exc:
            pytest.skip(f"the kernel or permissions refuse the namespaces: {exc}")
        run = session_run(tmp_path / "netns", scenario_file(tmp_path), "unicycle", duration_s, router_ns=hosts.router,
                          world_ns=world_ns, agent_ns={"red": red_ns, "blue": blue_ns}, router_listen=None,
                          connect=f"tls/{SUBNET}.1:{ROUTER_PORT}", processes=processes, timeout_s=120.0,
                          deadline_ms=100.0, while_running=partition, record=True)
    finally:
        end_all(hosts, processes)
    assert cut["up"] - cut["down"] >= PARTITION_S
    n_ticks = round(duration_s / 0.01)
    world = run["world"]
    assert world["end"] == "duration" and world["last_tick"] == n_ticks, world
    red, blue = world["commands"]["red"], world["commands"]["blue"]
    # About one missed tick per deadline while cut off (2 s / 100 ms), a few more on a loaded machine.
    assert 5 <= red["missed"] <= 60 and red["on_time"] + red["late"] + red["missed"] >= n_ticks, red
    assert blue["missed"] <= 5, blue
    log = (tmp_path / "netns" / "world.log").read_text()
    assert "deadline_miss" in log and "red sent no command in time" in log, log[-2000:]
    agent = run["agents"]["red"]
    assert agent["ticks"] >= n_ticks - red["missed"] - 5, agent  # it answered again after the partition
    assert run["poses"]["end"]["tick"] == n_ticks
    # The recording says what happened: red's missed ticks as the world reported them, and
    # the file verifies with every message the world published in it.
    from deploy.recording.recorder import counts_path
    from loopback import verify
    from messages.keys import Keys
    from rrd_rows import text_logs

    recording = tmp_path / "netns" / "session.rrd"
    verify(recording)
    misses = [line for line in text_logs(recording, "/log/events") if line.startswith("deadline_miss [red]")]
    assert misses and all("red sent no command in time" in line for line in misses), misses
    assert not any(line.startswith("deadline_miss [blue]") for line in text_logs(recording, "/log/events"))
    counts = json.loads(counts_path(recording).read_text())
    keys = Keys(counts["session"])
    assert counts["received"][keys.world_events()] == world["published"][keys.world_events()], counts
    print(f"\npartition {cut['up'] - cut['down']:.2f} s: red missed {red['missed']} ticks, late {red['late']}; "
          f"agent red skipped {agent['skipped_sensors']} sensors")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="the multi-host test's observer")
    parser.add_argument("what", choices=("observe",))
    parser.add_argument("--config", required=True, type=Path)
    parser.add_argument("--session", required=True)
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--timeout", type=float, default=60.0)
    a = parser.parse_args()
    sys.exit(observe(a.config, a.session, a.out, a.timeout))
