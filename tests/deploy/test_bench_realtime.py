"""The real-time benchmark on short runs: both bodies of the two-NAO pair and the four LIP
walkers are run and reported (no speed, and no outcome that the machine's load decides,
asserted)."""

from __future__ import annotations

from deploy.bench_realtime import bench_realtime


def test_a_short_realtime_benchmark_runs_the_pair_and_the_four_walkers(tmp_path):
    result = bench_realtime(seconds=3.0, pairs=1, out=tmp_path)
    late, prompt = result["two_naos"]
    assert (late["actuation_delay"], prompt["actuation_delay"]) == (1, 0)
    for run in (late, prompt, result["four_lip"]):
        # Real time on a shared machine: a robot may fall when too many commands miss; the
        # benchmark reports it, and the run still ends in order with its recording whole.
        assert run["end"] in ("duration", "fall") and run["failure"] is None, run
        assert 0 < run["ticks"] <= 300 and run["recording"]["verifies"] is True, run
        assert (run["end"] == "fall") == any(robot["fell"] for robot in run["robots"].values()), run
        for name, robot in run["robots"].items():
            assert robot["missed_share"] == round(robot["missed"] / run["ticks"], 4), (name, robot)
            assert 0.0 <= robot["missed_share"] <= 1.0 and robot["round_trip_ms"]["p50"] > 0, (name, robot)
    assert set(late["robots"]) == {"red", "blue"} and set(result["four_lip"]["robots"]) == {"p0", "e1", "p2", "e3"}
    assert result["four_lip"]["actuation_delay"] == 0 and result["four_lip"]["fidelity"] == "lip"
    assert len(result["missed_share_ratio_late_over_prompt"]) == 1
    mixed, external = result["naos_on_lola_sim"]
    assert (mixed["scenario"], external["scenario"]) == ("mixed", "external")
    for run, on_lola in ((mixed, {"red"}), (external, {"red", "blue"})):
        assert run["end"] in ("duration", "fall") and run["failure"] is None, run
        assert set(run["external"]) == on_lola and run["recording"]["verifies"] is True, run
        for name, body in run["external"].items():
            # lola-sim plays the robot at 12 ms whatever its agent does: it ran the whole run.
            assert body["lola_cycles"] >= 0.9 * run["ticks"] * 0.01 / 0.012, (name, body)
            assert 0 <= body["lola_missed"] <= body["lola_cycles"] and body["falls"] is not None, (name, body)
        assert len(run["evading_since_s"]) == 1


def test_only_the_record_benchmark_takes_a_viewer_and_the_others_say_so(capsys):
    from deploy.cli import main

    for target in ("realtime", "soak", "mutation", "inprocess", "gait", "system"):
        assert main(["bench", target, "--view", "9876"]) == 2, target
        assert "--view: only the record benchmark streams into a viewer" in capsys.readouterr().err, target
