import math

from robot_agent.params import MpcParams
from robot_agent.timeline import Footstep, GaitTimeline

P = MpcParams()


def make():
    return GaitTimeline(P, Footstep(0, 0.0625, 0, "left"), Footstep(0, -0.0625, 0, "right"))


def run(tl, ticks, step=0.03):
    landed = []
    for _ in range(ticks):
        win = tl.window(P.n_footsteps)
        nxt = win.support.xy + [step, 0.125 if win.sides[0] == "left" else -0.125]
        touched = tl.advance(Footstep(nxt[0], nxt[1], 0.0, win.sides[0]))
        if touched:
            landed.append(touched)
    return landed


def test_standing_never_schedules_a_footstep():
    tl = make()
    win = tl.window(P.n_footsteps)
    assert tl.state == "standing" and not win.single_support
    assert all(math.isinf(t) for t in win.landing)
    assert run(tl, 200) == []


def test_standing_start_then_alternating_steps():
    tl = make()
    tl.request(True, first_swing="left")
    win = tl.window(P.n_footsteps)
    assert win.support.side == "right" and win.previous.side == "left"
    assert win.landing[0] == P.start_double_support + P.single_support
    landed = run(tl, 300)  # 3 s: first step at 0.5 s, then one every 0.3 s
    assert len(landed) == 9
    assert [f.side for f in landed[:4]] == ["left", "right", "left", "right"]


def test_commit_window_freezes_only_the_end_of_the_swing():
    tl = make()
    tl.request(True)
    committed = []
    for _ in range(50):
        committed.append(tl.window(P.n_footsteps).committed)
        run(tl, 1)
    assert not any(committed[:47]) and all(committed[47:50])


def test_stop_lands_a_final_footstep_then_stands():
    tl = make()
    tl.request(True)
    run(tl, 100)
    tl.request(False)
    landed = run(tl, 100)
    assert len(landed) == 1  # the final footstep, beside the other foot
    assert tl.state == "standing"
    assert run(tl, 100) == []
    tl.request(True)
    assert len(run(tl, 100)) >= 2  # walks again


# --- the schedule the MPC sees, value by value ----------------------------------------------

import pytest  # noqa: E402

from robot_agent.timeline import STAND, Segment, Slot, other_side  # noqa: E402

DS, SS, START = P.double_support, P.single_support, P.start_double_support  # 0.1, 0.2, 0.3 s


def test_a_segment_ramps_alpha_over_its_span_and_holds_it_outside():
    ramp = Segment(start=0.1, end=0.3, a=-1, b=0, alpha0=0.5, alpha1=1.0)
    assert [ramp.alpha(t) for t in (0.0, 0.1, 0.2, 0.3, 0.5)] == pytest.approx([0.5, 0.5, 0.75, 1.0, 1.0])
    assert Segment(0.2, math.inf, 0, 1, 0.0, 0.5).alpha(0.3) == 0.5  # never ends: α1
    assert Segment(0.2, 0.2, 0, 1, 0.0, 0.5).alpha(0.2) == 0.5  # no span: α1


def test_the_segment_at_a_boundary_is_the_one_ending_there():
    tl = make()
    tl.request(True)
    win = tl.window(P.n_footsteps)
    assert win.segment_at(0.0) is win.segments[0]
    assert win.segment_at(START) is win.segments[0]  # the start's weight shift ends at 0.3 s
    assert win.segment_at(START + 1e-9) is win.segments[1]
    assert win.segment_at(100.0) is win.segments[-1]  # beyond the schedule: its last segment


def test_the_window_of_a_standing_start_lists_every_phase_and_landing():
    """From standing, asked to walk with the left foot first: the weight shifts onto the
    right foot (α ½ → 1 over 0.3 s), the left swings 0.2 s and lands at 0.5 s, then each
    footstep a double support of 0.1 s (α 0 → 1) and a single support of 0.2 s."""
    tl = make()
    tl.request(True, first_swing="left")
    win = tl.window(2)
    assert (win.support.side, win.previous.side, win.sides) == ("right", "left", ("left", "right"))
    assert win.landing == pytest.approx((START + SS, START + SS + DS + SS))
    expected = [(0.0, START, -1, 0, 0.5, 1.0), (START, START + SS, -1, 0, 1.0, 1.0),
                (0.5, 0.5 + DS, 0, 1, 0.0, 1.0), (0.6, 0.6 + SS, 0, 1, 1.0, 1.0),
                (0.8, 0.8 + DS, 1, 2, 0.0, 1.0), (0.9, 0.9 + SS, 1, 2, 1.0, 1.0)]
    got = [(s.start, s.end, s.a, s.b, s.alpha0, s.alpha1) for s in win.segments]
    assert got == [pytest.approx(e) for e in expected]
    assert (win.final_index, win.committed, win.single_support, win.swing_progress) == (None, False, False, 0.0)
    assert tl.state == "walking"


def test_first_swing_right_swaps_the_feet_and_the_window_moves_with_the_clock():
    tl = make()
    tl.request(True, first_swing="right")
    assert tl.window(2).support.side == "left" and tl.window(2).sides == ("right", "left")
    for _ in range(40):  # 0.4 s: 0.1 s into the first single support
        assert tl.advance(None) is None
    win = tl.window(2)
    assert win.single_support and win.swing_progress == pytest.approx(0.5)
    assert win.segments[0].start == pytest.approx(-0.4) and win.landing[0] == pytest.approx(0.1)


def test_a_stop_schedules_a_final_footstep_and_a_resume_cancels_it():
    tl = make()
    tl.request(True)
    run(tl, 60)  # walking, mid-slot
    tl.request(False)
    win = tl.window(2)
    assert tl.state == "stopping" and win.final_index == 1
    assert math.isfinite(win.landing[0]) and win.landing[1] == math.inf  # nothing after the final one
    last = win.segments[-1]
    assert (last.end, last.alpha0, last.alpha1) == (math.inf, 0.5, 0.5) and win.segments[-2].alpha1 == 0.5
    tl.request(True)  # asked to walk again before the final footstep landed
    assert tl.state == "walking" and tl.window(2).final_index is None
    assert all(math.isfinite(t) for t in tl.window(2).landing)


def test_after_the_final_footstep_the_robot_stops_then_stands():
    tl = make()
    tl.request(True)
    run(tl, 60)
    tl.request(False)
    states = []
    for _ in range(60):
        states.append(tl.state)
        run(tl, 1)
    assert states[0] == "stopping" and tl.state == "standing" and "walking" not in states
    assert tl.slots[0] is STAND and tl.window(2).landing == (math.inf, math.inf)


def walking_to_a_landing() -> GaitTimeline:
    """A timeline one tick before the first footstep lands (no footstep asked of it yet)."""
    tl = make()
    tl.request(True)
    for _ in range(49):
        assert tl.advance(None) is None
    return tl


def test_a_footstep_landing_on_the_wrong_side_or_none_is_refused():
    tl = walking_to_a_landing()
    with pytest.raises(ValueError, match="the swing foot must land on its own side"):
        tl.advance(Footstep(0.0, 0.0, 0.0, other_side(tl.window(1).sides[0])))
    with pytest.raises(ValueError, match="the swing foot must land on its own side"):
        walking_to_a_landing().advance(None)


def test_feet_must_carry_their_own_sides_and_slots_know_their_length():
    with pytest.raises(ValueError, match="left/right"):
        GaitTimeline(P, Footstep(0, 0.06, 0, "right"), Footstep(0, -0.06, 0, "right"))
    assert other_side("left") == "right" and other_side("right") == "left"
    assert Footstep(0.1, -0.2, 0.3, "left").xy.tolist() == [0.1, -0.2]
    assert Slot(10, 20, 0.0, 1.0).ticks == 30 and STAND.ticks == math.inf
