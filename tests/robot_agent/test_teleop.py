"""A velocity given by hand (`robot_agent.teleop`): the command line's --velocity and the
lines on the agent's standard input."""

from __future__ import annotations

import io
import logging
import threading

import pytest

from robot_agent.teleop import parse_velocity, read_velocities


def test_two_numbers_by_blanks_or_a_comma():
    assert parse_velocity("0.1 0") == (0.1, 0.0)
    assert parse_velocity(" -0.05,0.3 ") == (-0.05, 0.3)
    assert parse_velocity("0.1, -0.2") == (0.1, -0.2)


@pytest.mark.parametrize("text, message", [
    ("0.1", "expected two numbers"), ("0.1 0 0", "expected two numbers"), ("fast 0", "expected two numbers"),
    ("nan 0", "v must be a finite speed"), ("9 0", "v must be a finite speed within ±5.0 m/s"),
    ("0 inf", "ω must be a finite turn rate"), ("0 -25", "ω must be a finite turn rate within ±20.0 rad/s"),
])
def test_anything_else_is_refused_naming_where_it_came_from(text, message):
    with pytest.raises(ValueError) as err:
        parse_velocity(text, "--velocity")
    assert str(err.value).startswith("--velocity: ") and message in str(err.value)


def test_each_valid_line_changes_the_command_and_a_bad_one_is_logged_and_skipped(caplog):
    stream = io.StringIO("# a comment\n0.1 0\n\nforward please\n0.05 0.3\n0 0\n")
    applied: list[tuple[float, float]] = []
    with caplog.at_level(logging.INFO, logger="agent"):
        read_velocities(stream, lambda v, w: applied.append((v, w)), threading.Event()).join(timeout=5)
    assert applied == [(0.1, 0.0), (0.05, 0.3), (0.0, 0.0)]
    assert "standard input, line 4: expected two numbers 'v w' (m/s, rad/s), got 'forward please'; " \
           "the command stays as it was" in caplog.text


def test_the_reader_ends_when_told_to():
    stop = threading.Event()
    stop.set()
    applied: list = []
    read_velocities(io.StringIO("0.1 0\n"), lambda v, w: applied.append((v, w)), stop).join(timeout=5)
    assert applied == []
