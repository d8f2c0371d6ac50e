"""`pursuit agent --body`: the control period and the actuation delay the controller is
built for, from the body, the parameter file and the options, each over the last."""

from __future__ import annotations

import argparse

import pytest

from deploy.commands.agent import configure, controller_params
from deploy.errors import UsageError


def parsed(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    configure(parser)
    return parser.parse_args(["--name", "red", "--role", "pursuer", "--session", "s", "--fidelity", "mujoco", *argv])


def test_the_world_body_is_the_papers_10_ms_without_delay():
    params, period = controller_params(parsed())
    assert period == 0.01 and params.mpc.delta == 0.01 and params.walking.actuation_delay == 0
    assert params.mpc.single_support == 0.2


def test_a_lola_body_ticks_at_12_ms_one_cycle_late():
    params, period = controller_params(parsed("--body", "lola"))
    assert period == 0.012 and params.mpc.delta == 0.012 and params.walking.actuation_delay == 1
    assert params.mpc.ticks(params.mpc.single_support) == 16


def test_the_file_then_the_options_override_the_body(tmp_path):
    path = tmp_path / "late.toml"
    path.write_text("[walking]\nactuation_delay = 2\n")
    params, _ = controller_params(parsed("--body", "lola", "--params", str(path)))
    assert params.walking.actuation_delay == 2
    params, period = controller_params(parsed("--body", "lola", "--params", str(path), "--actuation-delay", "0",
                                              "--control-period", "0.01"))
    assert params.walking.actuation_delay == 0 and period == 0.01 and params.mpc.delta == 0.01


@pytest.mark.parametrize("argv, message", [
    (("--actuation-delay", "7"), "--actuation-delay: walking.actuation_delay: must be a whole number of ticks"),
    (("--control-period", "-0.01"), "--control-period: must be > 0 s"),
])
def test_bad_values_name_the_option(argv, message):
    with pytest.raises(UsageError, match=message):
        controller_params(parsed(*argv))
