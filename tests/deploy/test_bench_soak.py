"""The soak benchmark on a short real-time run: every process's memory is sampled and
summarised, and the run's and the recording's figures are there (no speed asserted)."""

from __future__ import annotations

import os
import subprocess
import sys

from deploy.bench_soak import _rss_mb, bench_soak


def test_rss_is_read_for_a_live_process_and_none_once_it_is_gone():
    assert _rss_mb(os.getpid()) > 10.0  # this interpreter, numpy loaded
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    assert _rss_mb(gone.pid) is None


def test_a_short_soak_samples_every_process_and_reports_the_run(tmp_path):
    result = bench_soak(0.15, fidelity="unicycle", out=tmp_path)
    assert result["end"] == "duration" and result["failure"] is None, result
    assert result["ticks"] == 900
    memory = result["memory"]
    assert set(memory) == {"router", "world", "agent-red", "agent-blue", "recorder", "launcher"}, memory
    for name, figures in memory.items():
        assert figures["samples"] >= 5 and figures["rss_max_mb"] >= figures["rss_first_mb"] > 0, (name, figures)
        assert figures["rss_slope_mb_per_min"] is not None and figures["cpu_s"] > 0, (name, figures)
    assert set(result["commands"]) == {"red", "blue"}
    recording = result["recording"]
    assert recording["files"] == ["session.rrd"] and recording["verifies"] is True, recording
    assert recording["complete"] == (not recording["messages_short"]), recording
