"""`pursuit bench realtime`: whole sessions in real time, with the recorder, as `pursuit run
--realtime` starts them, and what keeping to the wall clock costs the robots.

Two NAOs (`open`, MuJoCo) are run in pairs of runs back to back: their simulated bodies one
tick late as a NAO's LoLA is (the default of `pursuit run --realtime` at mujoco: each agent
has two periods to answer) and applying every command at once (one period), so that the
two are compared on the same machine at the same hour. Then four LIP walkers (a circle of
robots, roles alternating), whose bodies apply commands at once; then the sessions with
NAOs the world does not simulate, each on `pursuit lola-sim` and `pursuit nao-bridge` at
LoLA's 12 ms cycle: `mixed` (one beside a simulated NAO) and `external` (both).

Per run and robot: the commands missed (a tick stepped without the answer it was due) as a
count and a share of the ticks, the round trip from the sensors' publication to the
command's arrival (percentiles of every command that came in time to be used), the agent's
tick, the measurements it skipped, whether it fell; for a NAO on lola-sim, the cycles its
body missed and what its bridge's safety layer did; when the evader started to run and how
close the robots came; the recording's completeness (every key as many times in the file
as it was published) and whether it verifies; the machine's load around each run. Per pair
the ratio of the shares missed, late body over prompt one.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

from deploy.bench_soak import recording_figures
from deploy.bench_system import circle_scenario
from deploy.paths import SCENARIO_DIR


def _run(scenario_path: Path, fidelity: str, seconds: float, delay: int, out: Path) -> dict[str, Any]:
    from deploy.launcher import Launcher, RunOptions
    from world_sim.scenario import load_scenario

    spec = load_scenario(scenario_path).with_duration(seconds)
    options = RunOptions(scenario=spec, scenario_path=scenario_path, fidelity=fidelity, out=out, clock="realtime",
                         progress=None, record=True, actuation_delay=delay)
    load_before = os.getloadavg()
    summary = Launcher(options).run()
    ticks = round((summary.get("sim_time_s") or 0.0) / spec.control_period_s)
    robots = {}
    for name, robot in summary["robots"].items():
        missed = robot.get("missed_commands") or 0
        robots[name] = {"missed": missed, "missed_share": round(missed / ticks, 4) if ticks else None,
                        "round_trip_ms": robot.get("round_trip_ms"), "agent_tick_ms": robot.get("tick_ms"),
                        "skipped_sensors": (robot.get("agent") or {}).get("skipped_sensors"),
                        "fell": robot.get("fell")}
    external = {}
    for name, entry in (summary.get("external") or {}).items():
        sim, bridge = entry.get("lola_sim") or {}, entry.get("bridge") or {}
        interventions = bridge.get("interventions") or {}
        external[name] = {"lola_cycles": sim.get("cycles"), "lola_missed": sim.get("missed"), "fell": sim.get("fell"),
                          "max_tilt_deg": sim.get("max_tilt_deg"),
                          **{key: interventions.get(key) for key in ("holds", "late_cycles", "safe_stops", "falls")}}
    evaders = [robot.get("evading_since_s") for robot in summary["robots"].values() if robot.get("role") == "evader"]
    return {"scenario": spec.name, "fidelity": fidelity, "actuation_delay": summary.get("actuation_delay"),
            "end": summary.get("end"), "failure": summary.get("failure"), "ticks": ticks,
            "real_time_factor": summary.get("real_time_factor"), "robots": robots, "external": external,
            "evading_since_s": evaders, "min_distance_m": summary.get("min_distance_m"),
            "recording": recording_figures(summary, out),
            "load_average": [round(load_before[0], 2), round(os.getloadavg()[0], 2)]}


def _worst_share(run: dict[str, Any]) -> float | None:
    shares = [r["missed_share"] for r in run["robots"].values() if r["missed_share"] is not None]
    return max(shares) if shares else None


def bench_realtime(seconds: float = 60.0, pairs: int = 1, out: Path | None = None) -> dict[str, Any]:
    if not seconds > 0 or pairs < 1:
        raise ValueError(f"want seconds > 0 and at least one pair, got {seconds!r} s and {pairs!r}")
    out = out or Path(tempfile.mkdtemp(prefix="pursuit-realtime-"))
    nao_runs = []
    for pair in range(pairs):
        for delay in (1, 0):
            nao_runs.append(_run(SCENARIO_DIR / "open.toml", "mujoco", seconds, delay, out / f"nao-{pair}-delay{delay}"))
    ratios = []
    for late, prompt in zip(nao_runs[::2], nao_runs[1::2]):
        a, b = _worst_share(late), _worst_share(prompt)
        ratios.append(None if a is None or not b else round(a / b, 3))
    circle = out / "circle4.toml"
    circle.write_text(circle_scenario(4, seconds))
    lip = _run(circle, "lip", seconds, 0, out / "lip4")
    on_lola = [_run(SCENARIO_DIR / f"{name}.toml", "mujoco", seconds, 1, out / name) for name in ("mixed", "external")]
    return {"benchmark": "realtime", "seconds": seconds, "out": str(out), "two_naos": nao_runs,
            "missed_share_ratio_late_over_prompt": ratios, "four_lip": lip, "naos_on_lola_sim": on_lola,
            "targets": {"missed_share": 0.005}, "machine": {"cpus": os.cpu_count()}}
