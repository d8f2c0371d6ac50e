"""The system benchmark's generated scenarios load with the scenario schema."""

from __future__ import annotations

import math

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
    import subprocess
    import sys
    import time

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
