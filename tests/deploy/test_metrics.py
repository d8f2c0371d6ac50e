"""The run's metrics: the limit-cycle fit, and the controller table the agents get as TOML."""

from __future__ import annotations

import math

import numpy as np
import pytest

from deploy.toml_writer import toml_text
from deploy.metrics import fit_limit_cycle
from robot_agent.params import ControllerParams


def on_circle(centre, radius, start, sweep, n=200):
    angles = start + np.linspace(0.0, sweep, n)
    return np.column_stack([centre[0] + radius * np.cos(angles), centre[1] + radius * np.sin(angles)])


def test_two_robots_on_one_circle_a_quarter_turn_apart():
    pursuer = on_circle((1.0, -2.0), 0.8, 0.0, 3.0)
    evader = on_circle((1.0, -2.0), 0.8, math.pi / 2, 3.0)
    cycle = fit_limit_cycle(pursuer, evader)
    assert cycle["radius_m"] == pytest.approx(0.8, abs=1e-3)
    assert cycle["center"] == pytest.approx([1.0, -2.0], abs=1e-3)
    assert cycle["separation_m"] == pytest.approx(0.8 * math.sqrt(2), abs=1e-3)
    # Both move counter-clockwise, the evader a quarter turn ahead: its direction of
    # motion is the pursuer's turned by +π/2.
    assert cycle["relative_heading_rad"] == pytest.approx(math.pi / 2, abs=1e-3)


def test_no_cycle_from_straight_lines_or_a_short_arc():
    line = np.column_stack([np.linspace(0, 2, 100), np.zeros(100)])
    assert fit_limit_cycle(line, line + [0.0, 0.5]) is None
    arc = on_circle((0, 0), 1.0, 0.0, 0.3)
    assert fit_limit_cycle(arc, on_circle((0, 0), 1.0, 1.0, 0.3)) is None


def test_the_scenarios_controller_table_reaches_the_agents_as_toml(tmp_path):
    table = {"velocity": {"v_bar": 0.1, "k": 0.2, "release_radius": math.inf},
             "mpc": {"tail": "anticipative", "solver_max_iter": 100, "footstep_box_halved": True}}
    path = tmp_path / "controller.toml"
    path.write_text(toml_text(table))
    params = ControllerParams.from_toml(path)
    assert params.velocity.k == 0.2 and params.velocity.release_radius == math.inf
    assert params.mpc.tail == "anticipative" and params.mpc.solver_max_iter == 100 and params.mpc.footstep_box_halved


def test_nested_tables_arrays_and_arrays_of_tables_round_trip_through_toml(tmp_path):
    import tomllib

    table = {"name": "x y", "seed": 3, "gain": 1e-06, "nothing": float("-inf"), "flags": [True, False],
             "walking": {"gyro_feedback": [0.05, 0.03], "correction": {"gain": 0.0, "deadband": (0.06, 0.035)},
                         "kinematics": {"weights": {"com": 50.0}}},
             "robots": [{"name": "red", "x": -1.2, "fov": {"pursuer": 6.28}}, {"name": "blue", "x": 0.0}],
             "empty": {}, "odd key": 1}
    text = toml_text(table)
    parsed = tomllib.loads(text)
    table["walking"]["correction"]["deadband"] = [0.06, 0.035]  # TOML has arrays, not tuples
    assert parsed == table
    params = ControllerParams.from_mapping(tomllib.loads(toml_text({"walking": table["walking"]})))
    assert params.walking.correction.deadband == (0.06, 0.035) and params.walking.kinematics.weights.com == 50.0
