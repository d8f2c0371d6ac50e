"""The sensing oracle and the sensing service: hand-computed geometry for both obstacle
kinds, field-of-view edges, occlusion, noise, and invariance under moving the whole world."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from messages.angles import FULL_CIRCLE, wrap_angle
from messages.sensing import LineOfSightReply, LineOfSightRequest, ObstacleReply, ObstacleRequest
from world_sim.oracle import Pose, SensingOracle, SensorNoise
from world_sim.scenario import scenario_from_mapping
from world_sim.scene import Obstacle
from world_sim.sensing import SensingError, SensingService

ORIGIN = Pose(0.0, 0.0, 0.0)
EMPTY = SensingOracle([])


def cylinder(x, y, r):
    return Obstacle("cylinder", x, y, radius=r)


def box(x, y, hx, hy, yaw=0.0):
    return Obstacle("box", x, y, yaw, half_x=hx, half_y=hy)


# --- line of sight ------------------------------------------------------------------------


def test_bearing_is_in_the_askers_frame_and_only_an_evader_gets_range():
    seen = EMPTY.line_of_sight(ORIGIN, Pose(1.0, 1.0, 2.0), FULL_CIRCLE, with_range=True)
    assert seen.visible and seen.bearing == pytest.approx(math.pi / 4) and seen.range == pytest.approx(math.sqrt(2))
    turned = EMPTY.line_of_sight(Pose(0.0, 0.0, math.pi / 2), Pose(1.0, 0.0, 0.0), FULL_CIRCLE, with_range=False)
    assert turned.visible and turned.bearing == pytest.approx(-math.pi / 2) and turned.range is None
    behind = EMPTY.line_of_sight(Pose(1.0, 0.0, 0.0), ORIGIN, FULL_CIRCLE, with_range=False)
    assert behind.bearing == pytest.approx(-math.pi)  # straight behind wraps to -π


def test_field_of_view_edge_is_inside():
    fov = math.pi / 2  # ±45°
    on_edge = Pose(math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0)
    assert EMPTY.line_of_sight(ORIGIN, on_edge, fov, False).visible
    just_out = Pose(math.cos(math.pi / 4 + 1e-6), math.sin(math.pi / 4 + 1e-6), 0.0)
    assert not EMPTY.line_of_sight(ORIGIN, just_out, fov, False).visible
    mirrored = Pose(math.cos(-math.pi / 4 + 1e-6), math.sin(-math.pi / 4 + 1e-6), 0.0)
    assert EMPTY.line_of_sight(ORIGIN, mirrored, fov, False).visible
    assert not EMPTY.line_of_sight(ORIGIN, Pose(-1.0, 0.01, 0.0), fov, False).visible
    assert EMPTY.line_of_sight(ORIGIN, Pose(-1.0, 0.0, 0.0), FULL_CIRCLE, False).visible


def test_a_cylinder_occludes_only_what_is_behind_it():
    oracle = SensingOracle([cylinder(1.0, 0.0, 0.3)])
    assert not oracle.line_of_sight(ORIGIN, Pose(2.0, 0.0, 0.0), FULL_CIRCLE, True).visible
    # The segment to (2, 0.6) passes 0.287 m from the centre, the one to (2, 0.7) 0.330 m.
    assert not oracle.line_of_sight(ORIGIN, Pose(2.0, 0.6, 0.0), FULL_CIRCLE, True).visible
    assert oracle.line_of_sight(ORIGIN, Pose(2.0, 0.7, 0.0), FULL_CIRCLE, True).visible
    assert oracle.line_of_sight(ORIGIN, Pose(0.5, 0.0, 0.0), FULL_CIRCLE, True).visible  # in front of it


def test_a_box_occludes_by_its_turned_outline_and_a_grazing_line_sees():
    upright = SensingOracle([box(1.0, 0.0, 0.2, 0.5)])
    assert not upright.line_of_sight(ORIGIN, Pose(2.0, 0.0, 0.0), FULL_CIRCLE, False).visible
    assert upright.line_of_sight(Pose(0.0, 0.6, 0.0), Pose(2.0, 0.6, 0.0), FULL_CIRCLE, False).visible
    assert upright.line_of_sight(Pose(0.0, 0.5, 0.0), Pose(2.0, 0.5, 0.0), FULL_CIRCLE, False).visible
    # Turned 45°, a 0.2 m square reaches 0.141 m from its centre: a line at y = 0.12 hits
    # it, although it would miss the same square unturned.
    diamond = SensingOracle([box(1.0, 0.0, 0.1, 0.1, math.pi / 4)])
    square = SensingOracle([box(1.0, 0.0, 0.1, 0.1)])
    a, b = Pose(0.0, 0.12, 0.0), Pose(2.0, 0.12, 0.0)
    assert not diamond.line_of_sight(a, b, FULL_CIRCLE, False).visible
    assert square.line_of_sight(a, b, FULL_CIRCLE, False).visible


# --- closest obstacle ---------------------------------------------------------------------


def test_closest_point_of_a_cylinder():
    oracle = SensingOracle([cylinder(1.0, 0.0, 0.3)])
    seen = oracle.closest_obstacle(ORIGIN, FULL_CIRCLE, 2.0)
    assert seen.found and seen.range == pytest.approx(0.7) and seen.bearing == pytest.approx(0.0)
    turned = oracle.closest_obstacle(Pose(0.0, 0.0, math.pi / 2), math.pi, 2.0)  # on the edge: seen
    assert turned.found and turned.range == pytest.approx(0.7) and turned.bearing == pytest.approx(-math.pi / 2)
    assert not oracle.closest_obstacle(ORIGIN, FULL_CIRCLE, 0.69).found  # beyond max range


def test_a_partly_visible_cylinder_is_seen_where_the_field_of_view_edge_enters_it():
    # Facing +y with ±45°: the cylinder's closest point (0.2 m, bearing -90°) is outside the
    # view, but the right edge ray (world 45°) enters it at 0.7071 - sqrt(0.64 - 0.5).
    oracle = SensingOracle([cylinder(1.0, 0.0, 0.8)])
    seen = oracle.closest_obstacle(Pose(0.0, 0.0, math.pi / 2), math.pi / 2, 2.0)
    assert seen.found
    assert seen.range == pytest.approx(math.sqrt(0.5) - math.sqrt(0.14))
    assert seen.bearing == pytest.approx(-math.pi / 4)
    small = SensingOracle([cylinder(1.0, 0.0, 0.5)])  # the edge ray passes 0.707 m from it
    assert not small.closest_obstacle(Pose(0.0, 0.0, math.pi / 2), math.pi / 2, 2.0).found


def test_closest_point_of_a_box_turned_and_not():
    oracle = SensingOracle([box(2.0, 0.0, 0.5, 0.25)])
    ahead = oracle.closest_obstacle(ORIGIN, FULL_CIRCLE, 2.0)
    assert ahead.range == pytest.approx(1.5) and ahead.bearing == pytest.approx(0.0)
    corner = oracle.closest_obstacle(Pose(0.0, 1.0, 0.0), FULL_CIRCLE, 2.0)  # nearest (1.5, 0.25)
    assert corner.range == pytest.approx(math.hypot(1.5, 0.75))
    assert corner.bearing == pytest.approx(math.atan2(-0.75, 1.5))
    assert not oracle.closest_obstacle(Pose(0.0, 1.0, 0.0), FULL_CIRCLE, 1.6).found
    turned = SensingOracle([box(2.0, 0.0, 0.5, 0.25, math.pi / 2)])  # now 0.25 deep along x
    assert turned.closest_obstacle(ORIGIN, FULL_CIRCLE, 2.0).range == pytest.approx(1.75)
    # Partly visible box: a wall x in [1.75, 2.25], y in [-0.5, 2.5]; facing +y with ±45°
    # its closest point (1.75, 0) is out of view and the edge ray y = x enters at x = 1.75.
    wall = SensingOracle([box(2.0, 1.0, 1.5, 0.25, math.pi / 2)])
    partly = wall.closest_obstacle(Pose(0.0, 0.0, math.pi / 2), math.pi / 2, 3.0)
    assert partly.found and partly.range == pytest.approx(1.75 * math.sqrt(2)) and partly.bearing == pytest.approx(-math.pi / 4)


def test_the_nearest_visible_obstacle_wins_and_what_is_behind_does_not_count():
    oracle = SensingOracle([cylinder(-0.5, 0.0, 0.1), cylinder(1.0, 0.0, 0.2), box(3.0, 0.0, 0.5, 0.5)])
    assert oracle.closest_obstacle(ORIGIN, FULL_CIRCLE, 5.0).range == pytest.approx(0.4)  # behind, all-round view
    ahead = oracle.closest_obstacle(ORIGIN, math.pi / 2, 5.0)
    assert ahead.range == pytest.approx(0.8) and ahead.bearing == pytest.approx(0.0)
    assert not oracle.closest_obstacle(Pose(0.0, 0.0, math.pi / 2), 0.2, 5.0).found  # nothing up there
    assert not EMPTY.closest_obstacle(ORIGIN, FULL_CIRCLE, 5.0).found


def test_standing_inside_an_obstacle_reads_range_zero():
    seen = SensingOracle([box(0.0, 0.0, 0.5, 0.5)]).closest_obstacle(Pose(0.1, 0.0, 0.0), FULL_CIRCLE, 1.0)
    assert seen.found and seen.range == 0.0 and seen.bearing == pytest.approx(-math.pi)
    assert SensingOracle([cylinder(0.0, 0.0, 0.5)]).closest_obstacle(Pose(0.1, 0.0, 0.0), 0.5, 1.0).range == 0.0


# --- noise --------------------------------------------------------------------------------


def test_noise_is_seeded_unbiased_and_keeps_replies_in_bounds():
    oracle = SensingOracle([cylinder(1.0, 0.0, 0.3)], SensorNoise(bearing_std=0.02, range_std=0.05))
    other = Pose(2.0, 1.0, 0.0)
    exact = oracle.line_of_sight(ORIGIN, other, FULL_CIRCLE, True)
    first = oracle.line_of_sight(ORIGIN, other, FULL_CIRCLE, True, np.random.default_rng(5))
    assert first == oracle.line_of_sight(ORIGIN, other, FULL_CIRCLE, True, np.random.default_rng(5))
    assert first != exact
    rng = np.random.default_rng(1)
    draws = [oracle.line_of_sight(ORIGIN, other, FULL_CIRCLE, True, rng) for _ in range(2000)]
    bearings = np.array([d.bearing for d in draws])
    assert abs(bearings.mean() - exact.bearing) < 0.003 and bearings.std() == pytest.approx(0.02, rel=0.1)
    near = [oracle.closest_obstacle(ORIGIN, FULL_CIRCLE, 0.72, rng) for _ in range(200)]
    assert all(d.found and 0.0 <= d.range <= 0.72 for d in near)
    with pytest.raises(ValueError, match="range_std"):
        SensorNoise(range_std=-1.0)


def test_noise_is_the_generators_next_normals_scaled_bearing_first_then_range():
    """Noise on a true sighting is std × the generator's next standard normal, the bearing's
    drawn first, then the range's; each std alone adds noise to its own reading only."""
    other = Pose(2.0, 1.0, 0.0)
    for bearing_std, range_std in ((0.02, 0.05), (0.0, 0.05), (0.02, 0.0)):
        oracle = SensingOracle([], SensorNoise(bearing_std=bearing_std, range_std=range_std))
        noisy = oracle.line_of_sight(ORIGIN, other, FULL_CIRCLE, True, np.random.default_rng(9))
        z = np.random.default_rng(9).standard_normal(2)
        assert noisy.bearing == pytest.approx(math.atan2(1.0, 2.0) + bearing_std * z[0], abs=1e-15)
        assert noisy.range == pytest.approx(math.hypot(2.0, 1.0) + range_std * z[1], abs=1e-15)
    wall = SensingOracle([cylinder(1.0, 0.0, 0.5)], SensorNoise(bearing_std=0.01, range_std=0.02))
    seen = wall.closest_obstacle(ORIGIN, FULL_CIRCLE, 2.0, np.random.default_rng(4))
    z = np.random.default_rng(4).standard_normal(2)
    assert (seen.bearing, seen.range) == pytest.approx((0.01 * z[0], 0.5 + 0.02 * z[1]), abs=1e-15)


def test_a_noisy_range_is_clipped_at_zero_not_above():
    """A 1 cm range with 5 cm of noise: some draws go below zero and read 0 exactly, the
    others keep their small positive values."""
    oracle = SensingOracle([cylinder(0.51, 0.0, 0.5)], SensorNoise(range_std=0.05))
    rng = np.random.default_rng(2)
    ranges = [oracle.closest_obstacle(ORIGIN, FULL_CIRCLE, 1.0, rng).range for _ in range(200)]
    assert min(ranges) == 0.0 and 0.0 < np.median(ranges) < 0.05


def test_occlusion_between_the_robots_only_and_by_the_interior_only():
    """A cylinder behind the asker does not block; a short sight line (0.8 m) through a
    cylinder does; a line tangent to a cylinder grazes it and sees; of two cylinders, the
    one on the line blocks; a line touching only a box's corner sees; of two boxes, the one
    on the line blocks, one beyond the target does not."""
    behind = SensingOracle([cylinder(-0.5, 0.0, 0.2)])
    assert behind.line_of_sight(ORIGIN, Pose(2.0, 0.0, 0.0), FULL_CIRCLE, False).visible
    assert not SensingOracle([cylinder(0.4, 0.0, 0.1)]).line_of_sight(ORIGIN, Pose(0.8, 0.0, 0.0), FULL_CIRCLE,
                                                                      False).visible
    tangent = SensingOracle([cylinder(1.0, 0.5, 0.5)])
    assert tangent.line_of_sight(ORIGIN, Pose(2.0, 0.0, 0.0), FULL_CIRCLE, False).visible
    two = SensingOracle([cylinder(1.0, 0.0, 0.1), cylinder(-3.0, 4.0, 0.5)])
    assert not two.line_of_sight(ORIGIN, Pose(2.0, 0.0, 0.0), FULL_CIRCLE, False).visible
    corner = SensingOracle([box(1.0, 1.0, 0.5, 0.5)])  # its corner (0.5, 0.5) is on the line
    assert corner.line_of_sight(Pose(0.0, 1.0, 0.0), Pose(1.0, 0.0, 0.0), FULL_CIRCLE, False).visible
    boxes = SensingOracle([box(1.0, 0.0, 0.1, 0.1), box(-2.0, 3.0, 0.2, 0.2)])
    assert not boxes.line_of_sight(ORIGIN, Pose(2.0, 0.0, 0.0), FULL_CIRCLE, False).visible
    beyond = SensingOracle([box(3.0, 0.0, 0.2, 0.2)])
    assert beyond.line_of_sight(ORIGIN, Pose(2.0, 0.0, 0.0), FULL_CIRCLE, False).visible


def test_a_robot_on_the_askers_own_spot_is_seen_at_range_zero():
    oracle = SensingOracle([cylinder(1.0, 0.0, 0.3)])
    seen = oracle.line_of_sight(ORIGIN, ORIGIN, FULL_CIRCLE, True)
    assert seen.visible and seen.range == 0.0 and seen.bearing == 0.0
    hidden = oracle.line_of_sight(ORIGIN, Pose(2.0, 0.0, 0.0), FULL_CIRCLE, True)
    assert hidden.visible is False and hidden.bearing is None and hidden.range is None


def test_the_left_edge_of_the_view_and_a_box_entered_within_a_metre():
    """Facing +y with ±45°, a cylinder on the left is seen where the left edge ray (world
    135°) enters it, at bearing +π/4; a box the right edge ray enters 0.5·√2 m away reads
    that range."""
    left = SensingOracle([cylinder(-1.0, 0.0, 0.8)])
    seen = left.closest_obstacle(Pose(0.0, 0.0, math.pi / 2), math.pi / 2, 2.0)
    assert seen.found and seen.bearing == pytest.approx(math.pi / 4)
    assert seen.range == pytest.approx(math.sqrt(0.5) - math.sqrt(0.14))
    near_wall = SensingOracle([box(1.0, 1.0, 0.5, 2.0)])  # x in [0.5, 1.5]: the ray y = x enters at x = 0.5
    seen = near_wall.closest_obstacle(Pose(0.0, 0.0, math.pi / 2), math.pi / 2, 2.0)
    assert seen.found and seen.bearing == pytest.approx(-math.pi / 4) and seen.range == pytest.approx(0.5 * math.sqrt(2))


def test_an_obstacle_exactly_at_the_maximum_range_is_found():
    oracle = SensingOracle([cylinder(1.5, 0.0, 0.5)])  # its surface 1.0 m away
    assert oracle.closest_obstacle(ORIGIN, FULL_CIRCLE, 1.0).found
    assert not oracle.closest_obstacle(ORIGIN, FULL_CIRCLE, 1.0 - 1e-9).found


# --- moving the whole world changes nothing a robot sees ----------------------------------


def moved(pose: Pose, dx: float, dy: float, dyaw: float) -> Pose:
    c, s = math.cos(dyaw), math.sin(dyaw)
    return Pose(c * pose.x - s * pose.y + dx, s * pose.x + c * pose.y + dy, pose.yaw + dyaw)


def moved_obstacle(o: Obstacle, dx: float, dy: float, dyaw: float) -> Obstacle:
    p = moved(Pose(o.x, o.y, o.yaw), dx, dy, dyaw)
    return Obstacle(o.kind, p.x, p.y, wrap_angle(p.yaw), o.radius, o.half_x, o.half_y)


def same_angle(a, b):
    return a is None and b is None or abs(wrap_angle(a - b)) < 1e-9


def test_answers_are_invariant_under_a_rigid_motion_of_the_world():
    rng = np.random.default_rng(42)
    obstacles = [cylinder(0.5, 0.6, 0.3), cylinder(-1.0, -0.4, 0.2), box(1.2, -0.8, 0.4, 0.15, 0.7),
                 box(-0.3, 1.5, 0.2, 0.6, -1.1)]
    poses = [Pose(*rng.uniform(-2.0, 2.0, 2), rng.uniform(-math.pi, math.pi)) for _ in range(12)]
    base = SensingOracle(obstacles)
    for dx, dy, dyaw in [(3.0, -7.0, 0.0), (0.0, 0.0, 2.1), (-5.5, 1.25, -2.9)]:
        moved_oracle = SensingOracle([moved_obstacle(o, dx, dy, dyaw) for o in obstacles])
        for i, asker in enumerate(poses):
            far = moved(asker, dx, dy, dyaw)
            for fov in (FULL_CIRCLE, 2.0, 0.9):
                a = base.closest_obstacle(asker, fov, 1.5)
                b = moved_oracle.closest_obstacle(far, fov, 1.5)
                assert a.found == b.found and same_angle(a.bearing, b.bearing)
                assert a.range is None and b.range is None or abs(a.range - b.range) < 1e-9
                other = poses[(i + 1) % len(poses)]
                s = base.line_of_sight(asker, other, fov, True)
                t = moved_oracle.line_of_sight(far, moved(other, dx, dy, dyaw), fov, True)
                assert s.visible == t.visible and same_angle(s.bearing, t.bearing)
                assert s.range is None and t.range is None or abs(s.range - t.range) < 1e-9


def outline_distance(point: np.ndarray, o: Obstacle) -> float:
    """How far ``point`` is from the obstacle's outline (0 on it), from its geometry."""
    if o.kind == "cylinder":
        return abs(math.hypot(point[0] - o.x, point[1] - o.y) - o.radius)
    c, s = math.cos(o.yaw), math.sin(o.yaw)
    dx, dy = point[0] - o.x, point[1] - o.y
    local = np.abs([c * dx + s * dy, -s * dx + c * dy])
    outside = np.maximum(local - [o.half_x, o.half_y], 0.0)
    if outside.any():
        return float(np.linalg.norm(outside))
    return float(min(o.half_x - local[0], o.half_y - local[1]))


def segment_gap(a: Pose, b: Pose, o: Obstacle) -> float:
    """Distance from the segment a-b to a cylinder's centre, minus its radius: ≈ 0 grazes."""
    p, q, centre = np.array([a.x, a.y]), np.array([b.x, b.y]), np.array([o.x, o.y])
    d = q - p
    t = 0.0 if not d @ d else min(max(float((centre - p) @ d / (d @ d)), 0.0), 1.0)
    return float(np.linalg.norm(centre - (p + t * d))) - o.radius


coordinates = st.floats(-3.0, 3.0, allow_nan=False)
angles = st.floats(-math.pi, math.pi, allow_nan=False)
poses = st.builds(Pose, coordinates, coordinates, angles)
cylinders = st.builds(lambda x, y, r: cylinder(x, y, r), coordinates, coordinates, st.floats(0.05, 1.0))
boxes = st.builds(lambda x, y, hx, hy, yaw: box(x, y, hx, hy, yaw), coordinates, coordinates, st.floats(0.05, 1.0),
                  st.floats(0.05, 1.0), angles)
motions = st.tuples(st.floats(-20.0, 20.0), st.floats(-20.0, 20.0), st.floats(-7.0, 7.0))
fields_of_view = st.sampled_from([FULL_CIRCLE]) | st.floats(0.1, FULL_CIRCLE - 0.01)


@settings(max_examples=200, deadline=None)
@given(obstacles=st.lists(cylinders | boxes, max_size=5), asker=poses, motion=motions, fov=fields_of_view,
       max_range=st.floats(0.1, 10.0))
def test_the_closest_obstacle_is_the_same_in_a_moved_world(obstacles, asker, motion, fov, max_range):
    """Range and bearing are the asker's own: moving the whole world rigidly changes
    neither. Where two obstacle points tie for closest, rounding may pick the other one:
    then the moved answer must still be a point of an outline at the same range, in view."""
    base = SensingOracle(obstacles).closest_obstacle(asker, fov, max_range)
    moved_world = SensingOracle([moved_obstacle(o, *motion) for o in obstacles])
    answer = moved_world.closest_obstacle(moved(asker, *motion), fov, max_range)
    assert answer.found == base.found or abs((base.range or answer.range) - max_range) < 1e-9
    if not (base.found and answer.found):
        return
    assert answer.range == pytest.approx(base.range, abs=1e-9)
    if not same_angle(answer.bearing, base.bearing):
        direction = asker.yaw + answer.bearing
        point = np.array([asker.x, asker.y]) + answer.range * np.array([math.cos(direction), math.sin(direction)])
        assert min(outline_distance(point, o) for o in obstacles) < 1e-6 or answer.range == 0.0
        assert abs(answer.bearing) <= fov / 2 + 1e-9 or fov >= FULL_CIRCLE


@settings(max_examples=200, deadline=None)
@given(obstacles=st.lists(cylinders, max_size=5), asker=poses, other=poses, motion=motions, fov=fields_of_view,
       with_range=st.booleans())
def test_the_line_of_sight_is_the_same_in_a_moved_world(obstacles, asker, other, motion, fov, with_range):
    """Visibility, bearing and range do not change when the world moves rigidly, except
    where the line of sight grazes a cylinder (to rounding) or lies on the view's edge, or
    the two robots stand on the same spot (no bearing to speak of)."""
    assume(math.hypot(other.x - asker.x, other.y - asker.y) > 1e-6)
    base = SensingOracle(obstacles).line_of_sight(asker, other, fov, with_range)
    moved_world = SensingOracle([moved_obstacle(o, *motion) for o in obstacles])
    answer = moved_world.line_of_sight(moved(asker, *motion), moved(other, *motion), fov, with_range)
    bearing = wrap_angle(math.atan2(other.y - asker.y, other.x - asker.x) - asker.yaw)
    on_edge = fov < FULL_CIRCLE and abs(abs(bearing) - fov / 2) < 1e-9
    grazing = any(abs(segment_gap(asker, other, o)) < 1e-9 for o in obstacles)
    if on_edge or grazing:
        return
    assert answer.visible == base.visible
    assert same_angle(answer.bearing, base.bearing)
    assert (answer.range is None) == (base.range is None) == (not (with_range and base.visible))
    if base.range is not None:
        assert answer.range == pytest.approx(base.range, abs=1e-9)
        assert base.range == pytest.approx(math.hypot(other.x - asker.x, other.y - asker.y), abs=1e-12)


# --- the service that answers the wire requests -------------------------------------------

SCENARIO = {
    "name": "service", "duration_s": 1.0, "capture_radius_m": 0.2, "seed": 3,
    "obstacles": [{"kind": "cylinder", "x": 1.0, "y": 0.0, "radius": 0.3}],
    "robots": [{"name": "red", "role": "pursuer", "x": 0.0, "y": 0.0, "yaw": 0.0},
               {"name": "blue", "role": "evader", "x": 2.0, "y": 1.0, "yaw": math.pi},
               {"name": "green", "role": "evader", "x": 2.0, "y": 0.0, "yaw": 0.0}],
    "sensing": {"field_of_view_rad": {"evader": 2.0}, "max_range_m": 1.0, "line_of_sight_rate_hz": 25.0},
}


def poses_of(scenario, shift=0.0):
    return {r.name: Pose(r.x + shift, r.y, r.yaw) for r in scenario.robots}


def test_service_picks_the_nearest_visible_opponent_and_holds_camera_measurements():
    scenario = scenario_from_mapping(SCENARIO)
    service = SensingService(scenario)
    with pytest.raises(SensingError, match="not begun"):
        service.line_of_sight(LineOfSightRequest(robot="red", tick=0))
    assert service.hold_ticks == 4  # 25 Hz camera at 100 Hz control
    for tick in range(6):  # the robots slide along x; measurements at ticks 0 and 4
        service.update(tick, tick * 0.01, poses_of(scenario, 0.01 * tick))
    reply = service.line_of_sight(LineOfSightRequest(robot="red", tick=5))
    assert isinstance(reply, LineOfSightReply) and reply.tick == 4 and reply.time == pytest.approx(0.04)
    # green (2 m, straight ahead) hides behind the cylinder; blue (2.24 m) is seen.
    assert reply.target == "blue" and reply.visible and reply.range is None
    assert reply.bearing == pytest.approx(math.atan2(1.0, 2.0))
    blue = service.line_of_sight(LineOfSightRequest(robot="blue", tick=5))
    assert blue.target == "red" and blue.visible and blue.range == pytest.approx(math.hypot(2.0, 1.0))
    assert blue.bearing == pytest.approx(wrap_angle(math.atan2(-1.0, -2.0) - math.pi))
    green = service.line_of_sight(LineOfSightRequest(robot="green", tick=5))  # faces away, 2 rad view
    assert green.target == "red" and not green.visible and green.bearing is None
    obstacle = service.closest_obstacle(ObstacleRequest(robot="red", tick=5))
    assert isinstance(obstacle, ObstacleReply) and obstacle.tick == 5 and obstacle.found
    assert obstacle.range == pytest.approx(0.65) and obstacle.max_range == 1.0  # red is at x = 0.05 now
    assert obstacle.field_of_view == pytest.approx(FULL_CIRCLE)
    assert service.closest_obstacle(ObstacleRequest(robot="green", tick=5)).field_of_view == 2.0
    with pytest.raises(SensingError, match="no robot 'white'"):
        service.closest_obstacle(ObstacleRequest(robot="white", tick=5))


def test_service_answers_do_not_change_when_the_world_moves():
    scenario = scenario_from_mapping(SCENARIO)
    far = scenario.transformed(12.0, -3.0, 1.3)
    near_service, far_service = SensingService(scenario), SensingService(far)
    near_service.update(0, 0.0, poses_of(scenario))
    far_service.update(0, 0.0, poses_of(far))
    for robot in ("red", "blue", "green"):
        a = near_service.line_of_sight(LineOfSightRequest(robot=robot, tick=0))
        b = far_service.line_of_sight(LineOfSightRequest(robot=robot, tick=0))
        assert (a.target, a.visible) == (b.target, b.visible) and same_angle(a.bearing, b.bearing)
        c = near_service.closest_obstacle(ObstacleRequest(robot=robot, tick=0))
        d = far_service.closest_obstacle(ObstacleRequest(robot=robot, tick=0))
        assert c.found == d.found and same_angle(c.bearing, d.bearing)


def test_service_noise_depends_on_seed_robot_and_tick_not_on_query_order():
    noisy = dict(SCENARIO, sensing=dict(SCENARIO["sensing"], bearing_noise_std_rad=0.05, range_noise_std_m=0.05))
    scenario = scenario_from_mapping(noisy)
    first, second = SensingService(scenario), SensingService(scenario)
    for service in (first, second):
        service.update(0, 0.0, poses_of(scenario))
    a = [first.closest_obstacle(ObstacleRequest(robot=r, tick=0)) for r in ("red", "blue")]
    b = [second.closest_obstacle(ObstacleRequest(robot=r, tick=0)) for r in ("blue", "red")][::-1]
    assert a == b
    assert first.line_of_sight(LineOfSightRequest(robot="blue", tick=0)) == \
        second.line_of_sight(LineOfSightRequest(robot="blue", tick=0))
    other_seed = SensingService(scenario.with_seed(4))
    other_seed.update(0, 0.0, poses_of(scenario))
    assert other_seed.closest_obstacle(ObstacleRequest(robot="red", tick=0)) != a[0]


@pytest.mark.parametrize("a, b", [((-0.5, 0.0), (0.5, 0.0)), ((0.0, -0.5), (0.0, 0.5)), ((0.5, 0.1), (-0.5, 0.1))])
def test_a_segment_along_an_axis_through_an_axis_aligned_box_is_occluded(a, b):
    """The segment's direction in the box's frame is exactly (±1, 0) or (0, 1): one
    component 0 (parallel to two faces), the other ±1, and the box lies across it."""
    oracle = SensingOracle([box(0.0, 0.0, 0.2, 0.2)])
    assert oracle.occluded(a, b)
    side = (0.3, 0.0) if a[0] == b[0] else (0.0, 0.3)  # the same segment moved 0.3 m sideways misses it
    assert not oracle.occluded((a[0] + side[0], a[1] + side[1]), (b[0] + side[0], b[1] + side[1]))
