"""The system benchmark's generated scenarios load with the scenario schema; its CPU readings
and the runtime's cost weighed against the control's."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import pytest

from deploy.bench_system import circle_scenario
from world_sim.scenario import load_scenario


@pytest.mark.parametrize("n", [2, 4, 8])
def test_circle_scenarios_load_alternate_roles_and_face_the_centre(tmp_path, n):
    path = tmp_path / f"circle{n}.toml"
    path.write_text(circle_scenario(n, 10.0))
    scenario = load_scenario(path)
    assert len(scenario.robots) == n and scenario.duration_s == 10.0
    assert [r.role for r in scenario.robots] == ["pursuer", "evader"] * (n // 2)
    radii = {round(math.hypot(r.x, r.y), 9) for r in scenario.robots}
    assert len(radii) == 1
    for r in scenario.robots:  # heading towards the origin
        assert math.cos(r.yaw) * -r.x + math.sin(r.yaw) * -r.y == pytest.approx(math.hypot(r.x, r.y))
    a, b = scenario.robots[0], scenario.robots[1]
    assert math.hypot(a.x - b.x, a.y - b.y) >= 1.9 - 1e-9


def test_odd_counts_are_refused():
    with pytest.raises(ValueError):
        circle_scenario(3, 10.0)


def test_process_cpu_is_read_for_a_live_process_and_none_once_it_is_gone():
    from deploy.bench_system import _process_cpu_s

    busy = subprocess.Popen([sys.executable, "-c", "import time\nt = time.process_time()\n"
                             "while time.process_time() - t < 0.4: pass\ntime.sleep(30)"])
    try:
        give_up = time.monotonic() + 20.0
        while (_process_cpu_s(busy.pid) or 0.0) < 0.3:  # its own CPU, not the wall time since it started
            assert time.monotonic() < give_up, _process_cpu_s(busy.pid)
            time.sleep(0.05)
        assert _process_cpu_s(busy.pid) < 5.0
    finally:
        busy.kill()
        busy.wait()
    assert _process_cpu_s(busy.pid) is None


def test_threads_cpu_is_grouped_by_thread_name_pool_numbers_dropped():
    """A child with two busy threads named like a pool ("spin-0", "spin-1") and an idle
    main thread: their CPU adds up under "spin-"."""
    from deploy.bench_system import _threads_cpu_s

    code = (
        "import ctypes, threading, time\n"
        "libc = ctypes.CDLL(None)\n"
        "def spin(name):\n"
        "    libc.prctl(15, name.encode(), 0, 0, 0)\n"  # PR_SET_NAME: the OS thread's name
        "    end = time.thread_time() + 0.4\n"
        "    while time.thread_time() < end: pass\n"
        "    time.sleep(60)\n"
        "for i in range(2): threading.Thread(target=spin, args=(f'spin-{i}',), daemon=True).start()\n"
        "time.sleep(60)\n"
    )
    busy = subprocess.Popen([sys.executable, "-c", code])
    try:
        give_up = time.monotonic() + 60.0
        while _threads_cpu_s(busy.pid).get("spin-", 0.0) < 0.75:
            assert time.monotonic() < give_up, _threads_cpu_s(busy.pid)
            time.sleep(0.05)
        groups = _threads_cpu_s(busy.pid)
        assert "spin-0" not in groups and groups["spin-"] < 2.0 and groups.get("python", 0.0) < 0.5, groups
    finally:
        busy.kill()
        busy.wait()
    assert _threads_cpu_s(busy.pid) == {}


def test_the_runtime_is_weighed_against_the_controllers_and_the_physics_of_the_same_run():
    from deploy.bench_system import overhead

    summary = {"robots": {"red": {"agent": {"controller_cpu_ms": 1.0}}, "blue": {"agent": {"controller_cpu_ms": 1.5}}},
               "world": {"physics_cpu_ms": 0.5}}
    cpu = {"world": 1.5, "agent-red": 1.2, "agent-blue": 3.0, "router": 0.8, "recorder": 0.4, "launcher": 0.1}
    weighed = overhead(cpu, summary)
    assert weighed["control_cpu_ms"]["total"] == 3.0
    assert weighed["runtime_over_control"] == round(7.0 / 3.0, 3)
    assert weighed["agent_over_controller"] == {"red": 1.2, "blue": 2.0}
    # Without the control's own figures (a run of agents that do not report them) nothing is claimed.
    summary["world"]["physics_cpu_ms"] = None
    assert overhead(cpu, summary)["runtime_over_control"] is None
