"""Random obstacle fields: seeded, within their spec, checked from geometry here (a fine
grid of each outline, not the generator's own sampling), and valid scenarios."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from deploy.fields import CYCLE_CENTRE, CYCLE_RADIUS, PRESETS, FieldSpec, random_obstacles, random_scenario
from deploy.toml_writer import toml_text
from world_sim.scenario import load_scenario
from world_sim.scene import Obstacle

STARTS = [(-1.2, 0.0), (0.0, 0.0)]


def fine_outline(o: Obstacle, step: float = 0.002) -> np.ndarray:
    if o.kind == "cylinder":
        a = np.arange(0.0, 2 * math.pi, step / o.radius)
        return np.column_stack([o.x + o.radius * np.cos(a), o.y + o.radius * np.sin(a)])
    u = np.arange(-o.half_x, o.half_x + step, step)
    v = np.arange(-o.half_y, o.half_y + step, step)
    local = np.vstack([np.column_stack([u, np.full_like(u, s * o.half_y)]) for s in (-1, 1)]
                      + [np.column_stack([np.full_like(v, s * o.half_x), v]) for s in (-1, 1)])
    c, s = math.cos(o.yaw), math.sin(o.yaw)
    return np.column_stack([o.x + c * local[:, 0] - s * local[:, 1], o.y + s * local[:, 0] + c * local[:, 1]])


def inside(o: Obstacle, p: np.ndarray) -> np.ndarray:
    d = p - np.array([o.x, o.y])
    if o.kind == "cylinder":
        return np.hypot(d[:, 0], d[:, 1]) < o.radius
    c, s = math.cos(o.yaw), math.sin(o.yaw)
    return (np.abs(c * d[:, 0] + s * d[:, 1]) < o.half_x) & (np.abs(-s * d[:, 0] + c * d[:, 1]) < o.half_y)


def outline_gap(a: Obstacle, b: Obstacle) -> float:
    pa, pb = fine_outline(a), fine_outline(b)
    if inside(a, pb).any() or inside(b, pa).any():
        return -1.0
    return float(np.min(np.linalg.norm(pa[:, None, :] - pb[None, ::4, :], axis=2)))


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_fields_keep_their_gaps_counts_and_clear_starts(preset):
    spec = PRESETS[preset]
    counts = set()
    for seed in range(1, 9):
        field = random_obstacles(seed, spec)
        counts.add(len(field))
        assert spec.count[0] <= len(field) <= spec.count[1]
        for i, a in enumerate(field):
            assert a.kind in ("cylinder", "box")
            centre = math.hypot(a.x - CYCLE_CENTRE[0], a.y - CYCLE_CENTRE[1])
            assert centre <= CYCLE_RADIUS + spec.spread_m + 1e-3
            outline = fine_outline(a)
            for x, y in STARTS:
                assert np.min(np.hypot(outline[:, 0] - x, outline[:, 1] - y)) >= spec.start_clear_m - 0.003
            t = np.linspace(0, 1, 400)[:, None]
            segment = np.array(STARTS[0]) + t * (np.array(STARTS[1]) - np.array(STARTS[0]))
            assert not inside(a, segment).any()
            for b in field[i + 1:]:
                assert outline_gap(a, b) >= spec.gap_m - 0.005, f"seed {seed}: {a} and {b} closer than {spec.gap_m}"
    assert len(counts) > 1, "the count never varied over eight seeds"


def test_a_field_is_its_seeds_and_only_its_seeds():
    spec = PRESETS["sparse"]
    assert random_obstacles(5, spec) == random_obstacles(5, spec)
    assert random_obstacles(5, spec) != random_obstacles(6, spec)


def test_both_kinds_are_drawn_and_fields_stand_on_the_open_cycle():
    kinds, fields_on_cycle = set(), 0
    for seed in range(1, 11):
        touching = 0
        for o in random_obstacles(seed, PRESETS["sparse"]):
            kinds.add(o.kind)
            points = fine_outline(o)
            r = np.hypot(points[:, 0] - CYCLE_CENTRE[0], points[:, 1] - CYCLE_CENTRE[1])
            touching += bool(r.min() <= CYCLE_RADIUS <= r.max())
        fields_on_cycle += touching > 0
    assert kinds == {"cylinder", "box"}
    assert fields_on_cycle >= 9, "fields meant to stand in the robots' way miss the open-field cycle"


def test_a_random_scenario_is_a_valid_file_with_the_open_start(tmp_path):
    path = tmp_path / "f.toml"
    path.write_text(toml_text(random_scenario(4, PRESETS["dense"], name="dense-4")))
    scenario = load_scenario(path)
    assert scenario.name == "dense-4" and scenario.seed == 4
    assert [(r.x, r.y) for r in scenario.robots] == STARTS
    assert scenario.controller["footsteps"]["k_obs"] == 0.05  # Section V's, from open.toml
    assert len(scenario.obstacles) == len(random_obstacles(4, PRESETS["dense"]))


def test_an_impossible_field_is_refused_not_thinned():
    spec = dataclasses.replace(PRESETS["sparse"], count=(9, 9), gap_m=2.0, attempts=3000)
    with pytest.raises(ValueError, match="no field of 9 obstacles"):
        random_obstacles(1, spec)
    with pytest.raises(ValueError, match="count"):
        FieldSpec(count=(4, 2))


def test_pursuit_scenario_random_and_check(tmp_path):
    import subprocess
    import sys

    from deploy.paths import REPO

    def cli(*args):
        return subprocess.run([sys.executable, "-m", "deploy.cli", "scenario", *args], cwd=REPO, capture_output=True,
                              text=True, timeout=120)

    made = cli("random", "--seed", "11", "--preset", "dense", "--out", str(tmp_path / "d.toml"))
    assert made.returncode == 0, made.stderr
    assert len(load_scenario(tmp_path / "d.toml").obstacles) == len(random_obstacles(11, PRESETS["dense"]))
    checked = cli("check", str(tmp_path / "d.toml"))
    assert checked.returncode == 0 and "robots red (pursuer)" in checked.stdout
    for shipped in ("on-path", "wall-across", "corridor", "corner"):
        assert cli("check", shipped).returncode == 0
    refused = cli("random", "--seed", "1", "--obstacles", "5-2")
    assert refused.returncode != 0 and "K1 <= K2" in refused.stderr
